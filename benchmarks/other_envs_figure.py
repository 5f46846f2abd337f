"""Learning curves of the other-env runs, from the checked-in JSON of
``benchmarks/other_envs.py``.

    python -m benchmarks.other_envs_figure DIR    # writes DIR/curves.png and DIR/table.md

(``results/other-envs/inverted_pendulum-cpu/`` was drawn this way.)

Reads every ``DIR/*.json`` (one file per method, or one file holding several); per
method, the deterministic policy's evaluation return after each chunk (mean over seeds,
with the per-seed values as dots), the uniform random policy's return (the floor) and
the task's reference returns where known.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

#: env -> (label, return) lines drawn on the figure (see README.md for the sources)
REFERENCES = {
    "brax:inverted_pendulum": (("episode maximum", 1000.0), ("Gymnasium 'solved'", 950.0)),
}


def load(folder: Path) -> tuple[dict, list[dict]]:
    """(the first file's payload, every method's result) from ``folder/*.json``, by
    algorithm with its vanilla run first."""
    payloads = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    if not payloads:
        raise SystemExit(f"no JSON files in {folder}")
    shared = {(p["config"]["env"], p["config"]["seeds"], p["config"]["steps"]) for p in payloads}
    if len(shared) > 1:
        raise SystemExit(f"the files in {folder} differ in env, seeds or steps: {shared}")
    results = [r for p in payloads for r in p["results"]]
    # by algorithm, its vanilla run first
    results.sort(key=lambda r: (r["algo"], r["repr"] != "none", r["repr"]))
    return payloads[0], results


def table(first: dict, results: list[dict]) -> str:
    """Markdown: final return (mean +/- std over seeds, per-seed values), best
    evaluation, compile and wall time per method."""
    env, floor = first["config"]["env"], first["random_policy"]
    lines = [
        f"{env}, {first['config']['seeds']} seeds, {first['config']['steps']:,} steps per "
        f"seed, on {first['machine']['device']} (jax {first['machine']['jax']}); uniform "
        f"random policy {floor['mean']:.1f} +/- {floor['std']:.1f}",
        "",
        "| method | final return | per seed | best evaluation (mean) | compile s | wall s |",
        "|---|---:|---|---:|---:|---:|",
    ]
    for r in results:
        final = np.asarray(r["curve"]["eval_return"][-1])
        best = max(np.mean(v) for v in r["curve"]["eval_return"])
        seeds = ", ".join(f"{v:.0f}" for v in final)
        lines.append(
            f"| {r['method']} | {final.mean():.1f} +/- {final.std():.1f} | {seeds} | "
            f"{best:.1f} | {r['compile_s']:.1f} | {r['wall_s']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def figure(first: dict, results: list[dict], out: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for r in results:
        steps = np.asarray(r["curve"]["step"])
        returns = np.asarray(r["curve"]["eval_return"])  # (evaluations, seeds)
        (line,) = ax.plot(steps, returns.mean(1), marker="o", label=r["method"])
        ax.scatter(
            np.repeat(steps, returns.shape[1]),
            returns.ravel(),
            s=8,
            alpha=0.35,
            color=line.get_color(),
        )
    env = first["config"]["env"]
    for label, value in REFERENCES.get(env, ()):
        ax.axhline(value, color="grey", ls=":", lw=1)
        ax.text(
            0.01,
            value,
            label,
            fontsize=7,
            color="grey",
            va="bottom",
            transform=ax.get_yaxis_transform(),
        )
    ax.axhline(first["random_policy"]["mean"], color="k", ls="--", lw=1, label="random policy")
    ax.set_xlim(0, None)
    ax.set(
        xlabel="env steps per seed",
        ylabel="evaluation return",
        title=f"{env}, {first['config']['seeds']} seeds ({first['machine']['device']})",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit(__doc__)
    folder = Path(argv[0])
    first, results = load(folder)
    figure(first, results, folder / "curves.png")
    (folder / "table.md").write_text(table(first, results))
    print((folder / "table.md").read_text())


if __name__ == "__main__":
    main(sys.argv[1:])
