"""The arms of sweeps side by side (the authors'-protocol arms, ablations): per arm and
evaluation, the seed mean of SR, SPL and DTS, full and at the authors' cap, with a
bootstrap interval, and the probability that the arm beats a reference arm.

    python -m jaxogn.analysis.arms SWEEP_DIR... --base SWEEP_DIR/base --out arms.md
    python -m jaxogn.analysis.arms TD3_SWEEP... --against STO_SWEEP...   # the ranking

With ``--against``, the i-th arm is paired with the i-th arm of the other list (the same
protocol arm of another method) and the table gives both methods' SR, the
difference of their seed means with its bootstrap interval (each side's seeds resampled
on their own: the two methods' runs are independent) and P(other > arm), at each
evaluation step.

Statistics: each seed's score is its mean over the evaluation's 24 targets x trials
episodes (the targets are not independent runs, the seeds are). The interval is the
percentile bootstrap of the seed mean (seeds resampled with replacement, 5 000 times);
P(arm > base) is the Mann-Whitney probability over (arm seed, base seed) pairs, ties
counted one half, with its bootstrap interval (both sides' seeds resampled).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jaxogn.analysis.stats import improvement_probability, mean_interval
from jaxogn.analysis.tables import markdown_table

#: Evaluation fields of a row: (metrics.jsonl key, column title).
METRICS = (("sr", "SR"), ("spl", "SPL"), ("dts", "DTS"), ("cap_sr", "SR at the cap"))
#: Last-chunk diagnostics of a row (mean over seeds), where the run logs them.
DIAGNOSTICS = (
    ("repr_sigma", "mean sigma"),
    ("repr_sigma_min", "min sigma"),
    ("repr_kl", "KL"),
    ("critic_loss", "critic loss"),
)
REPS = 5000


@dataclass(frozen=True)
class Arm:
    """One arm's records: ``name`` (sweep dir / point label), its metrics.jsonl lines,
    and ``method``, the method's display name (config.json's, without a point label)."""

    name: str
    records: list[dict]
    method: str = ""

    @property
    def evals(self) -> dict[int, dict]:
        return {r["step"]: r for r in self.records if r["kind"] == "eval"}

    def scores(self, key: str, step: int) -> np.ndarray:
        """Per-seed values of ``key`` at evaluation ``step`` (seeds,)."""
        return np.asarray(self.evals[step][key], float)

    @property
    def last_chunk(self) -> dict:
        return [r for r in self.records if r["kind"] == "chunk"][-1]


def read_arm(path: Path) -> Arm:
    """The arm at ``path`` (a run directory: a sweep's point, or a single run)."""
    lines = (path / "metrics.jsonl").read_text().splitlines()
    config = path / "config.json"
    method = json.loads(config.read_text()).get("method", "") if config.exists() else ""
    return Arm(
        f"{path.parent.name}/{path.name}",
        [json.loads(x) for x in lines if x.strip()],
        method.split(" ")[0] or path.parent.name,
    )


def sweep_arms(path: Path) -> list[Arm]:
    """A sweep directory's arms in its order (sweep.json), or one run directory."""
    spec = path / "sweep.json"
    if not spec.exists():
        return [read_arm(path)]
    return [read_arm(path / name) for name in json.loads(spec.read_text())["points"]]


def interval(x: np.ndarray) -> str:
    low, high = mean_interval(x, reps=REPS)
    return f"{np.mean(x):.3f} [{low:.2f}, {high:.2f}]"


def improvement(x: np.ndarray, y: np.ndarray, seed: int = 0) -> str:
    """P(x > y) over seed pairs with its bootstrap interval (both sides resampled)."""
    rng = np.random.default_rng(seed)
    point = improvement_probability(x[:, None], y[:, None])
    boot = [
        improvement_probability(rng.choice(x, x.size)[:, None], rng.choice(y, y.size)[:, None])
        for _ in range(1000)
    ]
    low, high = np.percentile(boot, [2.5, 97.5])
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def ranking(arms: list[Arm], others: list[Arm]) -> tuple[list[str], list[list[str]]]:
    """One row per pair ``(arms[i], others[i])`` (the same protocol arm of two methods):
    at each evaluation step both sides' SR seed means, then at the last step the
    difference (other - arm) with its bootstrap interval and P(other > arm) with its
    interval."""
    if len(arms) != len(others) or not arms:
        raise ValueError(f"pair the arms one to one: {len(arms)} against {len(others)}")
    steps = sorted(arms[0].evals)
    last = steps[-1]
    names = [arms[0].method, others[0].method]
    header = [f"arm, {names[0]}", f"arm, {names[1]}", "seeds"]
    header += [f"SR @ {s // 1000} K, {n}" for s in steps for n in names]
    header += [f"{names[1]} - {names[0]} @ {last // 1000} K", f"P({names[1]} > {names[0]})"]
    rows = []
    for arm, other in zip(arms, others, strict=True):
        x, y = arm.scores("sr", last), other.scores("sr", last)
        row = [arm.name, other.name, f"{x.size} / {y.size}"]
        row += [f"{np.mean(a.scores('sr', s)):.3f}" for s in steps for a in (arm, other)]
        row += [difference(y, x), improvement(y, x)]
        rows.append(row)
    return header, rows


def difference(y: np.ndarray, x: np.ndarray, seed: int = 0) -> str:
    """mean(y) - mean(x) with the percentile bootstrap interval, each side resampled."""
    rng = np.random.default_rng(seed)
    boot = rng.choice(y, (REPS, y.size)).mean(1) - rng.choice(x, (REPS, x.size)).mean(1)
    low, high = np.percentile(boot, [2.5, 97.5])
    return f"{np.mean(y) - np.mean(x):+.3f} [{low:+.2f}, {high:+.2f}]"


def table(arms: list[Arm], base: Arm) -> tuple[list[str], list[list[str]]]:
    """One row per arm: seeds, then at each evaluation step SR (and at the last step
    every metric of ``METRICS`` with its interval, P(SR > base's), P(SR at the cap >
    base's)), then the last chunk's diagnostics and the ratio of the encoder's gradient
    norms from the representation loss and from the critic loss."""
    steps = sorted(base.evals)
    last = steps[-1]
    header = ["arm", "seeds"] + [f"SR @ {s // 1000} K" for s in steps[:-1]]
    header += [f"{title} @ {last // 1000} K" for _, title in METRICS]
    header += ["P(SR > base)", "P(SR at cap > base)"] + [t for _, t in DIAGNOSTICS]
    header.append("encoder grad, repr / critic")
    rows = []
    for arm in arms:
        row = [arm.name, str(arm.scores("sr", last).size)]
        row += [f"{np.mean(arm.scores('sr', s)):.3f}" for s in steps[:-1]]
        row += [interval(arm.scores(key, last)) for key, _ in METRICS]
        row += [
            improvement(arm.scores(key, last), base.scores(key, last)) for key in ("sr", "cap_sr")
        ]
        losses = arm.last_chunk["losses"]
        row += [f"{np.mean(losses[k]):.3g}" if k in losses else "-" for k, _ in DIAGNOSTICS]
        row.append(_grad_ratio(losses))
        rows.append(row)
    return header, rows


def _grad_ratio(losses: dict) -> str:
    """'40x': the encoder's gradient norm from the representation loss over the one from
    the critic loss (seed means); '-' without an encoder, 'critic stopped' at 0."""
    if "grad_norm_encoder_repr" not in losses:
        return "-"
    critic = float(np.mean(losses["grad_norm_encoder_critic"]))
    if critic == 0:
        return "critic stopped"
    return f"{float(np.mean(losses['grad_norm_encoder_repr'])) / critic:.0f}x"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxogn.analysis.arms", description=__doc__)
    p.add_argument("dirs", nargs="+", type=Path, help="sweep directories or run directories")
    p.add_argument("--base", type=Path, help="the reference arm's run directory")
    p.add_argument(
        "--against",
        type=Path,
        nargs="+",
        help="another method's arms, one for each arm given: print the ranking instead",
    )
    p.add_argument("--out", type=Path, help="markdown file (default: print)")
    args = p.parse_args(argv)
    if (args.base is None) == (args.against is None):
        p.error("give exactly one of --base (the arms table) and --against (the ranking)")
    try:
        arms = [a for d in args.dirs for a in sweep_arms(d)]
        if args.against:
            others = [a for d in args.against for a in sweep_arms(d)]
            header, rows = ranking(arms, others)
        else:
            header, rows = table(arms, read_arm(args.base))
    except (OSError, KeyError, ValueError, IndexError) as e:
        print(f"arms: {e}", file=sys.stderr)
        return 2
    text = markdown_table(header, rows) + "\n"
    if args.out:
        args.out.write_text(text)
    else:
        print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
