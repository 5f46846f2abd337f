"""``jaxogn report RUN_DIRS... --out DIR``: statistics, figures and tables of finished runs.

Reads run directories (``config.json``, ``metrics.jsonl``, ``eval/step_<N>.npz``,
optional ``cost.json``; see ``rundir``) and writes under ``--out``:

    report.md        the report, embedding everything below with relative links
    figures/*.png    aggregates, IQM curves, performance profiles, probability of
                     improvement, SR/SPL/DTS curves, trajectories (top and side views)
    tables/*.csv     the numbers behind every figure and table

Scores (rliable, Agarwal et al. 2021): per (seed, target) the mean return over the
trials, divided by the largest such mean reached by the ``normaliser`` method (the
paper: TD3) at any checkpoint; without that method, by the largest over all runs.
Runs are seeds, tasks are the targets. Bootstrap CIs come from ``jaxogn.analysis.stats``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jaxogn.analysis import sections, stats
from jaxogn.analysis.runs import ReportError, load_run, unique_methods
from jaxogn.analysis.styles import default_pairs, families, method_styles, sort_methods
from jaxogn.analysis.tables import Markdown

__all__ = ["ReportError", "build_report"]


def build_report(
    run_dirs: list[Path],
    out_dir: Path,
    *,
    pairs: Sequence[tuple[str, str]] | None = None,
    targets: Sequence[Sequence[float]] | None = None,
    seed: int = 0,
    reps: int = 2000,
    normaliser: str = "TD3",
    trajectory_method: str | None = None,
    trajectory_seed: int = 0,
    labels: Sequence[str | None] | None = None,
) -> Path:
    """Write the report of ``run_dirs`` under ``out_dir``; returns the path of report.md.

    Args:
        run_dirs: run directories (one method each, method names unique).
        out_dir: output directory (created; existing report files are replaced).
        pairs: (X, Y) method pairs for the probability of improvement; default:
            TS vs TC, AmelPredSto vs vanilla and AmelPredDet vs vanilla per algorithm,
            where both runs exist.
        targets: target positions (m) of the trajectory figures, each matched to the
            nearest evaluation target; default: the paper's real-world targets.
        seed, reps: bootstrap seed and replications (``jaxogn.analysis.stats``).
        normaliser: method whose maximum mean return normalises the scores.
        trajectory_method: method of the trajectory figures (default: highest IQM).
        trajectory_seed: seed index whose trials are drawn.
        labels: a name per run directory that replaces its method in the report (None
            keeps the method), so two runs of one method compare side by side.
    """
    if not run_dirs:
        raise ReportError("no run directories given")
    labels = [None] * len(run_dirs) if labels is None else list(labels)
    if len(labels) != len(run_dirs):
        raise ReportError(f"{len(labels)} labels for {len(run_dirs)} run directories")
    loaded = [load_run(p, label) for p, label in zip(run_dirs, labels, strict=True)]
    runs = sort_methods({r.method: r for r in unique_methods(loaded)})
    pairs = default_pairs(list(runs)) if pairs is None else [tuple(p) for p in pairs]
    sections.check_choices(runs, pairs, reps, trajectory_method, trajectory_seed)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportError(f"--out {out_dir} is a file; the report needs a directory")
    try:
        for sub in ("figures", "tables"):
            (out_dir / sub).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ReportError(f"cannot write --out {out_dir} ({e.strerror}); choose another") from None
    ctx = sections.Context(
        runs, method_styles(list(runs)), families(list(runs)), out_dir, Markdown(out_dir)
    )

    norm = stats.normalise({m: r.mean_returns for m, r in runs.items()}, reference=normaliser)
    final = {m: s[..., -1] for m, s in norm.scores.items()}
    ctx.md.heading(1, "jaxogn report")
    ctx.md.text(sections.runs_table(runs))
    sections.scores_section(ctx, norm, normaliser)
    agg = stats.aggregates(final, seed=seed, reps=reps)
    sections.aggregates_section(ctx, agg)
    sections.curves_section(ctx, stats.iqm_curves(norm.scores, seed=seed, reps=reps))
    lo = min(0.0, min(float(s.min()) for s in final.values()))
    hi = max(1.0, max(float(s.max()) for s in final.values()))
    taus = np.linspace(lo, hi, 101)
    sections.profiles_section(
        ctx, taus, stats.performance_profiles(final, taus, seed=seed, reps=reps)
    )
    poi = stats.probability_of_improvement(final, pairs, seed=seed, reps=reps) if pairs else {}
    sections.improvement_section(ctx, poi)
    sections.navigation_section(ctx)
    best = max(agg, key=lambda m: agg[m].point[0])
    sections.trajectory_section(
        ctx, trajectory_method or best, trajectory_method is None, targets, trajectory_seed
    )
    sections.diagnostics_section(ctx)
    sections.complexity_section(ctx)
    ctx.md.text(
        f"Bootstrap: {reps} stratified replications, seed {seed}, 95 % percentile "
        "intervals (rliable)."
    )
    return ctx.md.write("report.md")
