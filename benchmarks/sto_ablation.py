"""The AmelPredSto ablation's tables and figure, from the checked-in sweep records.

    python -m benchmarks.sto_ablation [FINDINGS]   # writes FINDINGS/sto_ablation.{csv,png}
                                                   # and FINDINGS/sto_ablation_b128.csv

``FINDINGS`` defaults to the checkout's ``results/findings``. Reads
``sto-ablation/<point>/`` (one ``jaxogn train --sweep`` run: TD3-AmelPredSto, paper
preset, 10 seeds per point, 90 000 steps, evaluations after chunks 5 and 10; each
point's values are its ``config.json``'s ``sweep`` field) and, for reference, the
vanilla TD3 record ``results/paper-grid/td3`` (5 seeds); and ``sto-ablation-b128/<point>/``
(the same method at batch 128, repr_coef 1 and 0), set against the batch-256 points
with the same targets and sigma floor at the evaluation steps both have.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxogn.analysis.stats import mean_interval  # noqa: E402

RESULTS = Path(__file__).parents[1] / "results"
DIAGNOSTICS = ("repr_sigma_min", "repr_kl", "repr_z_saturated", "critic_loss")


def records(run: Path) -> list[dict]:
    return [json.loads(line) for line in (run / "metrics.jsonl").open()]


def point_values(run: Path) -> dict[str, str]:
    """The sweep point's values (name -> value as written), from its ``config.json``."""
    sweep = json.loads((run / "config.json").read_text())["sweep"]
    return dict(part.split("=") for part in sweep.split(","))


def find_point(folder: Path, **values: str) -> Path:
    """The point of the sweep in ``folder`` with these values."""
    (run,) = (p for p in folder.iterdir() if p.is_dir() and point_values(p) == values)
    return run


def grad_ratio(losses: dict) -> float:
    """Mean over seeds of the encoder's gradient norm from the KL over that from the
    critic loss (NaN without an encoder)."""
    if "grad_norm_encoder_repr" not in losses:
        return float("nan")
    repr_norm = np.asarray(losses["grad_norm_encoder_repr"])
    return float(np.mean(repr_norm / np.asarray(losses["grad_norm_encoder_critic"])))


def write_csv(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def summarise(run: Path) -> dict:
    recs = records(run)
    evals = {r["step"]: r for r in recs if r["kind"] == "eval"}
    chunks = [r for r in recs if r["kind"] == "chunk"]
    last = chunks[-1]["losses"]
    sr90 = np.asarray(evals[90_000]["sr"])
    lo, hi = mean_interval(sr90)
    return {
        "seeds": len(sr90),
        "sr_45k": float(np.mean(evals[45_000]["sr"])),
        "sr_90k": float(sr90.mean()),
        "sr_90k_lo": float(lo),
        "sr_90k_hi": float(hi),
        "spl_90k": float(np.mean(evals[90_000]["spl"])),
        "dts_90k": float(np.mean(evals[90_000]["dts"])),
        **{k: float(np.mean(last[k])) for k in DIAGNOSTICS if k in last},
        "grad_repr_over_critic": grad_ratio(last),
        "curves": {
            k: [float(np.mean(c["losses"][k])) for c in chunks] for k in DIAGNOSTICS if k in last
        },
    }


def eval_sr(run: Path) -> dict[int, np.ndarray]:
    """Per-seed success rate at each evaluation step."""
    return {r["step"]: np.asarray(r["sr"]) for r in records(run) if r["kind"] == "eval"}


def batch_rows(sweep: Path, b128: Path) -> list[dict]:
    """Batch 128 against 256 (sampled targets, sigma floor 1e-5) per repr_coef: SR with
    its 95 % interval at every evaluation step the two runs share, and the KL, min sigma
    and encoder gradient ratio (KL's over the critic's) of the chunk ending at the last
    of those steps."""
    rows = []
    for coef in ("1.0", "0.0"):
        runs = {
            128: find_point(b128, repr_coef=coef),
            256: find_point(sweep, repr_coef=coef, repr_target_sample="1.0", repr_min_std="1e-05"),
        }
        srs = {b: eval_sr(run) for b, run in runs.items()}
        steps = sorted(set(srs[128]) & set(srs[256]))
        for batch, run in runs.items():
            last = next(r for r in records(run) if r["kind"] == "chunk" and r["step"] == steps[-1])
            row = {"repr_coef": coef, "batch": batch, "seeds": len(srs[batch][steps[-1]])}
            for step in steps:
                lo, hi = mean_interval(srs[batch][step])
                row |= {f"sr_{step}": srs[batch][step].mean(), f"lo_{step}": lo, f"hi_{step}": hi}
            losses = last["losses"]
            row |= {
                "chunk": last["chunk"],
                "kl": float(np.mean(losses["repr_kl"])),
                "sigma_min": float(np.mean(losses["repr_sigma_min"])),
                "grad_repr_over_critic": grad_ratio(losses),
            }
            rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    findings = Path(argv[0]) if argv else RESULTS / "findings"
    sweep, b128 = findings / "sto-ablation", findings / "sto-ablation-b128"
    td3_run = findings.parent / "paper-grid" / "td3"
    points = {p: summarise(p) for p in sorted(sweep.iterdir()) if p.is_dir()}
    td3 = summarise(td3_run) if td3_run.exists() else None
    rows = []
    for run, s in sorted(points.items(), key=lambda kv: -kv[1]["sr_90k"]):
        rows.append({**point_values(run), **{k: x for k, x in s.items() if k != "curves"}})
    write_csv(findings / "sto_ablation.csv", rows)

    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8))
    labels = [
        f"coef {float(r['repr_coef']):g}\n{'sample' if float(r['repr_target_sample']) else 'mean'}"
        f"\n>= {float(r['repr_min_std']):g}"
        for r in rows
    ]
    sr = np.array([r["sr_90k"] for r in rows])
    err = np.array([[r["sr_90k"] - r["sr_90k_lo"], r["sr_90k_hi"] - r["sr_90k"]] for r in rows]).T
    colors = ["tab:green" if float(r["repr_coef"]) == 0 else "tab:purple" for r in rows]
    axes[0].bar(range(len(rows)), sr, yerr=err, color=colors, capsize=3)
    if td3 is not None:
        axes[0].axhline(td3["sr_90k"], color="k", ls="--", lw=1, label="TD3 (5 seeds)")
        axes[0].legend(fontsize=8)
    axes[0].set_xticks(range(len(rows)), labels, fontsize=7)
    axes[0].set_xlabel("repr_coef, target features, sigma floor", fontsize=8)
    axes[0].set_ylabel("SR at 90 K steps (10 seeds, 95 % CI)")
    for ax, key, title in zip(
        axes[1:],
        ("repr_sigma_min", "repr_kl", "repr_z_saturated"),
        ("min sigma of the Sto encoder", "KL (the Sto loss)", "fraction of |z| > 0.99"),
        strict=True,
    ):
        for run, s in points.items():
            v = point_values(run)
            if float(v["repr_target_sample"]) != 1.0:
                continue
            style = "-" if float(v["repr_coef"]) else ":"
            ax.plot(
                np.arange(1, len(s["curves"][key]) + 1) * 9,
                s["curves"][key],
                style,
                label=f"coef {float(v['repr_coef']):g}, min_std {float(v['repr_min_std']):g}",
            )
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps (K)")
        if key == "repr_sigma_min":
            ax.set_yscale("log")
    axes[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(findings / "sto_ablation.png", dpi=120)
    if b128.exists():
        write_csv(findings / "sto_ablation_b128.csv", batch_rows(sweep, b128))


if __name__ == "__main__":
    main()
