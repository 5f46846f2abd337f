"""The sections of ``report.md``: each writes its figures and CSV tables under the
output directory and appends its markdown blocks to the ``Context``'s writer.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jaxogn.analysis import stats
from jaxogn.analysis.figures import (
    STEPS_LABEL,
    Arena,
    Band,
    Style,
    aggregates_figure,
    bands_figure,
    improvement_figure,
    navigation_figure,
    trajectories_figure,
)
from jaxogn.analysis.runs import COST_KEYS, NAV_KEYS, TRAJECTORY_ARRAYS, ReportError, Run
from jaxogn.analysis.tables import Markdown, markdown_table, thousands
from jaxogn.env import CAUSES
from jaxogn.task.params import (
    AREA_HIGH,
    AREA_LOW,
    PAPER_REAL_WORLD_TARGETS,
    TaskParams,
    make_task,
)


@dataclass(frozen=True)
class Context:
    """What every report section needs: runs by method, styles, families, output."""

    runs: dict[str, Run]
    styles: dict[str, Style]
    groups: dict[str, list[str]]
    out_dir: Path
    md: Markdown


def check_choices(runs, pairs, reps, trajectory_method, trajectory_seed) -> None:
    """Reject unknown method names, bad reps and seed indices before any statistics."""
    methods = list(runs)
    tasks = {r.mean_returns.shape[1] for r in runs.values()}
    if len(tasks) != 1:
        raise ReportError(f"runs evaluate different numbers of targets: {sorted(tasks)}")
    for name in [*(m for pair in pairs for m in pair), trajectory_method or methods[0]]:
        if name not in runs:
            raise ReportError(f"method {name!r} is not among the runs: {', '.join(methods)}")
    if isinstance(reps, bool) or not isinstance(reps, int) or reps <= 0:
        raise ReportError(f"reps must be a positive int, got {reps!r}")
    candidates = [runs[trajectory_method]] if trajectory_method else list(runs.values())
    seeds = min(r.mean_returns.shape[0] for r in candidates)
    if not 0 <= trajectory_seed < seeds:
        raise ReportError(
            f"trajectory seed {trajectory_seed} out of range: runs have {seeds} seeds"
        )


def score_definition(norm: stats.Normalisation, normaliser: str) -> str:
    """What ``stats.normalise`` did, in words: the division by the reference's (or all
    runs') maximum, or the min-max scaling it falls back to."""
    r = "R, the per (seed, target, checkpoint) mean return over the trials"
    if norm.reference is None:
        source = f"all runs (no {normaliser} run is present)"
    else:
        source = f"{norm.reference} at any checkpoint"
    if norm.offset == 0.0:
        return f"Scores: {r}, divided by {norm.normaliser:.3f}, the maximum of R over {source}."
    return (
        f"Scores: {r}, min-max scaled, (R - {norm.offset:.3f}) / ({norm.normaliser:.3f} - "
        f"{norm.offset:.3f}), with {norm.normaliser:.3f} the maximum of R over {source} and "
        f"{norm.offset:.3f} the minimum of R over all runs: that maximum is not positive, "
        "so dividing by it (the paper's normalisation) would flip the order."
    )


def scores_section(ctx: Context, norm: stats.Normalisation, normaliser: str) -> None:
    tasks = next(iter(ctx.runs.values())).mean_returns.shape[1]
    ctx.md.text(
        f"{score_definition(norm, normaliser)} Runs are seeds, tasks are the {tasks} targets."
    )
    rows = []
    for m, r in ctx.runs.items():
        by_step = np.moveaxis(r.mean_returns, -1, 0)  # (C, S, 24), rows step-major
        scores = np.moveaxis(norm.scores[m], -1, 0)
        for (c, s, t), value in np.ndenumerate(by_step):
            rows.append([m, int(r.steps[c]), s, t, value, scores[c, s, t]])
    _csv(
        ctx.out_dir / "tables" / "scores.csv",
        ["method", "step", "seed", "target", "mean_return", "score"],
        rows,
    )
    ctx.md.link("Per (seed, target, checkpoint) mean returns and scores", "tables/scores.csv")


def aggregates_section(ctx: Context, agg: dict[str, stats.Estimate]) -> None:
    ctx.md.heading(2, "Aggregate scores at the last checkpoint")
    aggregates_figure(
        agg, stats.AGGREGATE_NAMES, ctx.styles, ctx.out_dir / "figures" / "aggregates.png"
    )
    ctx.md.image("Aggregate scores", "figures/aggregates.png")
    names = stats.AGGREGATE_NAMES
    ctx.md.table(
        ["method", *names],
        [
            [m, *(_ci(e.point[i], e.low[i], e.high[i]) for i in range(len(names)))]
            for m, e in agg.items()
        ],
    )
    _csv(
        ctx.out_dir / "tables" / "aggregates.csv",
        ["method", "metric", "estimate", "ci_low", "ci_high"],
        [
            [m, n, e.point[i], e.low[i], e.high[i]]
            for m, e in agg.items()
            for i, n in enumerate(names)
        ],
    )
    ctx.md.link("CSV", "tables/aggregates.csv")


def curves_section(ctx: Context, curves: dict[str, stats.Estimate]) -> None:
    ctx.md.heading(2, "Sample efficiency: IQM over checkpoints")
    ylim = _limits([e.low for e in curves.values()] + [e.high for e in curves.values()])
    for name, members in ctx.groups.items():
        file = f"figures/iqm_{_slug(name)}.png"
        bands = {m: Band(ctx.runs[m].steps / 1e3, *_est(curves[m])) for m in members}
        bands_figure(
            bands,
            ctx.styles,
            ctx.out_dir / file,
            title=f"IQM normalised score: {name}",
            xlabel=STEPS_LABEL,
            ylabel="IQM normalised score (95 % CI)",
            ylim=ylim,
        )
        ctx.md.image(f"IQM curves, {name}", file)
    _csv(
        ctx.out_dir / "tables" / "iqm_curves.csv",
        ["method", "step", "iqm", "ci_low", "ci_high"],
        [
            [m, int(s), *v]
            for m, e in curves.items()
            for s, *v in zip(ctx.runs[m].steps, e.point, e.low, e.high, strict=True)
        ],
    )
    ctx.md.link("CSV", "tables/iqm_curves.csv")


def profiles_section(ctx: Context, taus: np.ndarray, profiles: dict[str, stats.Estimate]) -> None:
    ctx.md.heading(2, "Performance profiles at the last checkpoint")
    for name, members in ctx.groups.items():
        file = f"figures/profile_{_slug(name)}.png"
        bands = {m: Band(taus, *_est(profiles[m])) for m in members}
        bands_figure(
            bands,
            ctx.styles,
            ctx.out_dir / file,
            title=f"Performance profile: {name}",
            xlabel="normalised score τ",
            ylabel="fraction of (seed, target) scores > τ",
            ylim=(-0.02, 1.02),
            markers=False,
        )
        ctx.md.image(f"Performance profile, {name}", file)
    _csv(
        ctx.out_dir / "tables" / "profiles.csv",
        ["method", "tau", "fraction", "ci_low", "ci_high"],
        [
            [m, t, *v]
            for m, e in profiles.items()
            for t, *v in zip(taus, e.point, e.low, e.high, strict=True)
        ],
    )
    ctx.md.link("CSV", "tables/profiles.csv")


def improvement_section(ctx: Context, poi: dict[tuple[str, str], stats.Estimate]) -> None:
    ctx.md.heading(2, "Probability of improvement")
    if not poi:
        ctx.md.text(
            "No pair of runs to compare (TS vs TC, or AmelPredSto or AmelPredDet vs "
            "vanilla, of one algorithm); name pairs with `--pair X:Y`."
        )
        return
    improvement_figure(poi, ctx.styles, ctx.out_dir / "figures" / "improvement.png")
    ctx.md.image("Probability of improvement", "figures/improvement.png")
    ctx.md.table(
        ["X", "Y", "P(X > Y) (95 % CI)"],
        [[x, y, _ci(e.point, e.low, e.high)] for (x, y), e in poi.items()],
    )
    _csv(
        ctx.out_dir / "tables" / "improvement.csv",
        ["x", "y", "probability", "ci_low", "ci_high"],
        [[x, y, float(e.point), float(e.low), float(e.high)] for (x, y), e in poi.items()],
    )
    ctx.md.link("CSV", "tables/improvement.csv")


def navigation_section(ctx: Context) -> None:
    """SR/SPL/DTS curves per family, the last-checkpoint table and termination causes."""
    ctx.md.heading(2, "Navigation metrics")
    nav = {m: _nav_curves(r) for m, r in ctx.runs.items() if r.nav}
    if nav:
        ctx.md.text(
            "Mean (line) and standard deviation (band, ddof 0) across seeds of the "
            "success rate (SR), success weighted by path length (SPL) and distance to "
            "success (DTS): the distance from the final position to the goal ring, "
            "max(0, d - D_g) + max(0, D_risk - d) with d the final distance to the target "
            f"({_radii(ctx.runs)}), so an episode that ends by crashing into "
            "the risk disk scores its depth into the disk, not 0. Runs recorded before "
            "this definition (jaxogn < 0.2) logged max(0, d - D_g)."
        )
        dts_max = max(float(np.max(c["dts"].high)) for c in nav.values())
        for name, members in ctx.groups.items():
            members = [m for m in members if m in nav]
            if not members:
                continue
            file = f"figures/navigation_{_slug(name)}.png"
            panels = [
                ("SR (%)", {m: nav[m]["sr"] for m in members}, (-3.0, 103.0)),
                ("SPL (%)", {m: nav[m]["spl"] for m in members}, (-3.0, 103.0)),
                ("DTS (m)", {m: nav[m]["dts"] for m in members}, (0.0, 1.05 * dts_max + 1e-3)),
            ]
            navigation_figure(
                panels, ctx.styles, ctx.out_dir / file, title=f"Navigation metrics: {name}"
            )
            ctx.md.image(f"Navigation metrics, {name}", file)
        header, rows = _metrics_rows(ctx.runs)
        ctx.md.text("At the last checkpoint (mean ± std over seeds):")
        formats = ("{:.1f} ± {:.1f}", "{:.1f} ± {:.1f}", "{:.3f} ± {:.3f}", "{:.2f} ± {:.2f}")
        ctx.md.table(
            ["method", "step", "SR (%)", "SPL (%)", "DTS (m)", "return"],
            [
                [
                    m,
                    thousands(step),
                    *(f.format(*v[2 * i : 2 * i + 2]) for i, f in enumerate(formats)),
                ]
                for m, step, *v in rows
            ],
        )
        _csv(ctx.out_dir / "tables" / "metrics.csv", header, rows)
        ctx.md.link("CSV", "tables/metrics.csv")
        _csv(
            ctx.out_dir / "tables" / "navigation.csv",
            ["method", "step", *(f"{k}_{s}" for k in NAV_KEYS for s in ("mean", "std"))],
            [[m, step, *v] for m, r in ctx.runs.items() for step, v in _nav_rows(r)],
        )
        ctx.md.link("Every checkpoint (CSV)", "tables/navigation.csv")
    else:
        ctx.md.text("No evaluation lines in metrics.jsonl: no SR/SPL/DTS curves.")
    causes = _cause_rows(ctx.runs)
    ctx.md.text("Termination causes at the last checkpoint (fraction of episodes, all seeds):")
    ctx.md.table(["method", *CAUSES], [[m, *(f"{c:.2f}" for c in v)] for m, *v in causes])
    _csv(ctx.out_dir / "tables" / "causes.csv", ["method", *CAUSES], causes)
    ctx.md.link("CSV", "tables/causes.csv")


def trajectory_section(ctx: Context, method: str, best: bool, targets, seed: int) -> None:
    ctx.md.heading(2, "Trajectories")
    files = _trajectories(ctx.runs[method], targets, seed, ctx.out_dir)
    ctx.md.text(
        f"{method} ({'highest IQM' if best else 'chosen'}), seed {seed}, last checkpoint: "
        "every trial towards each target; top (x, y) and side (x, z) views, flight area "
        "(blue box), goal zone (green ring) and risk zone (pink disk)."
    )
    for caption, file in files:
        ctx.md.image(caption, file)


def complexity_section(ctx: Context) -> None:
    rows = [
        [r.cost.get("method", m), *(int(r.cost[k]) for k in COST_KEYS)]
        for m, r in ctx.runs.items()
        if r.cost is not None
    ]
    if not rows:
        return
    ctx.md.heading(2, "Complexity")
    ctx.md.table(
        ["method", "learning params", "learning MACs", "eval params", "eval MACs"],
        [[r[0], *(thousands(v) for v in r[1:])] for r in rows],
    )
    _csv(ctx.out_dir / "tables" / "complexity.csv", ["method", *COST_KEYS], rows)
    ctx.md.link("CSV", "tables/complexity.csv")


def _est(e: stats.Estimate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return e.point, e.low, e.high


def _limits(arrays: list[np.ndarray]) -> tuple[float, float]:
    lo, hi = min(float(a.min()) for a in arrays), max(float(a.max()) for a in arrays)
    pad = 0.05 * max(hi - lo, 1e-3)
    return min(lo - pad, 0.0), hi + pad


def _nav_curves(run: Run) -> dict[str, Band]:
    """SR and SPL in %, DTS in m: mean +/- std (ddof 0) across seeds per checkpoint."""
    if not run.nav:
        return {}
    steps = np.array(list(run.nav), float) / 1e3
    out = {}
    for key, scale in (("sr", 100.0), ("spl", 100.0), ("dts", 1.0)):
        values = np.stack([v[key] for v in run.nav.values()]) * scale
        mean, std = values.mean(1), values.std(1)
        out[key] = Band(steps, mean, mean - std, mean + std)
    return out


def _nav_rows(run: Run) -> list[tuple[int, list[float]]]:
    return [
        (step, [f(v[k]) for k in NAV_KEYS for f in (np.mean, np.std)])
        for step, v in run.nav.items()
    ]


def _metrics_rows(runs: dict[str, Run]) -> tuple[list[str], list[list]]:
    """Last-checkpoint SR (%), SPL (%), DTS (m), return: mean and std over seeds."""
    header = [
        "method",
        "step",
        "SR (%)",
        "SR std",
        "SPL (%)",
        "SPL std",
        "DTS (m)",
        "DTS std",
        "return",
        "return std",
    ]
    rows = []
    for m, r in runs.items():
        if not r.nav:
            continue
        step, v = list(r.nav.items())[-1]
        scale = {"sr": 100.0, "spl": 100.0, "dts": 1.0, "return": 1.0}
        rows.append([m, step, *(f(v[k] * scale[k]) for k in NAV_KEYS for f in (np.mean, np.std))])
    return header, rows


def _cause_rows(runs: dict[str, Run]) -> list[list]:
    rows = []
    for m, r in runs.items():
        cause = r.episodes()["cause"]
        rows.append([m, *(float(np.mean(cause == i)) for i in range(len(CAUSES)))])
    return rows


def runs_table(runs: dict[str, Run]) -> str:
    rows = []
    for m, r in runs.items():
        cfg = r.config
        recorded = cfg.get("method", m)
        rows.append(
            [
                m if recorded == m else f"{m} ({recorded})",
                f"`{r.path}`",
                r.mean_returns.shape[0],
                thousands(r.steps[-1]),
                ", ".join(thousands(s) for s in r.steps),
                cfg.get("preset", "?"),
                cfg.get("protocol", "paper"),
                cfg.get("backend", "?"),
            ]
        )
    header = [
        "method",
        "run directory",
        "seeds",
        "last step",
        "checkpoints (env steps per seed)",
        "preset",
        "protocol",
        "backend",
    ]
    return markdown_table(header, rows)


def _trajectories(run: Run, targets, seed: int, out_dir: Path) -> list[tuple[str, str]]:
    """Trajectory figures of one seed at the last checkpoint; (caption, relative file)."""
    step = int(run.steps[-1])
    ep = run.episodes()
    missing = [k for k in (*TRAJECTORY_ARRAYS, "targets", "start") if k not in ep]
    if missing:
        raise ReportError(f"{run.files[-1]} lacks {', '.join(missing)}")
    task = run_task(run)
    arena = Arena(
        np.asarray(AREA_LOW),
        np.asarray(AREA_HIGH),
        float(task.d_risk),
        float(task.d_goal),
        float(task.goal_outer),
        ep["start"].astype(float),
    )
    grid = ep["targets"].astype(float)
    wanted = np.asarray(PAPER_REAL_WORLD_TARGETS if targets is None else targets, float)
    if wanted.ndim != 2 or wanted.shape[1] != 3:
        raise ReportError(f"trajectory targets must be (x, y, z) positions, got {wanted.tolist()}")
    files = []
    for point in wanted:
        k = int(np.argmin(np.linalg.norm(grid - point, axis=1)))
        success = ep["success"][seed, k].astype(bool)
        where = "({:.2f}, {:.2f}, {:.2f}) m".format(*grid[k])
        title = (
            f"{run.method}, seed {seed}, step {thousands(step)}: target {k} {where}, "
            f"SR {100 * success.mean():.0f} % of {success.size} "
            f"trial{'' if success.size == 1 else 's'}"
        )
        file = f"figures/trajectories_target{k:02d}.png"
        trajectories_figure(
            arena,
            grid[k],
            ep["positions"][seed, k].astype(float),
            ep["valid"][seed, k].astype(bool),
            success,
            out_dir / file,
            title=title,
            obstacles=ep["obstacles"][seed, k].astype(float) if "obstacles" in ep else None,
        )
        files.append((f"Trajectories towards target {k} {where}", file))
    return files


def _ci(point, low, high) -> str:
    return f"{float(point):.3f} [{float(low):.3f}, {float(high):.3f}]"


def run_task(run: Run) -> TaskParams:
    """The run's task (config.json's task overrides; the paper task for runs without)."""
    try:
        return make_task(run.config.get("task"))
    except (TypeError, ValueError):
        return TaskParams()


def _radii(runs: dict[str, Run]) -> str:
    """'D_risk = 0.22 m, D_g = 0.345 m' of the runs' tasks (each run's where they differ)."""
    radii = {
        m: f"D_risk = {float(t.d_risk):.3g} m, D_g = {float(t.d_goal):.3g} m"
        for m, t in ((m, run_task(r)) for m, r in runs.items())
    }
    if len(set(radii.values())) == 1:
        return next(iter(radii.values()))
    return "; ".join(f"{m}: {v}" for m, v in radii.items())


def _chunk_sizes(runs: dict[str, Run]) -> str:
    """'9 000 env steps per seed' of the runs' chunks (per run where they differ)."""
    sizes = {m: r.config.get("chunk_steps") for m, r in runs.items()}
    if None in sizes.values():
        return "its env steps per seed"
    if len(set(sizes.values())) == 1:
        return f"{thousands(next(iter(sizes.values())))} env steps per seed"
    return "env steps per seed: " + ", ".join(f"{m} {thousands(n)}" for m, n in sizes.items())


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _csv(path: Path, header: list[str], rows: list[list]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row in rows:
            writer.writerow([f"{v:.6g}" if isinstance(v, float | np.floating) else v for v in row])


#: Training diagnostics plotted per method (AmelPredSto's investigation), with labels.
DIAGNOSTICS = {
    "repr_loss": "representation loss",
    "critic_loss": "critic loss",
    "repr_sigma": "Sto encoder sigma (mean)",
    "repr_sigma_min": "Sto encoder sigma (min)",
    "repr_kl": "KL (Sto loss)",
    "repr_z_abs": "mean |z|",
    "repr_z_saturated": "fraction of |z| > 0.99",
    "grad_norm_encoder_critic": "encoder gradient norm from the critic loss",
    "grad_norm_encoder_repr": "encoder gradient norm from the representation loss",
}


def diagnostics_section(ctx: Context) -> None:
    """Training diagnostics over the chunks: mean and std across seeds, one figure per
    quantity that some run logged (representation losses, Sto sigma and KL, latent
    saturation, the encoder's gradient norms from each loss)."""
    logged = {key: [m for m, r in ctx.runs.items() if key in r.training] for key in DIAGNOSTICS}
    logged = {k: v for k, v in logged.items() if v}
    if not logged:
        return
    ctx.md.heading(2, "Training diagnostics")
    ctx.md.text(
        f"Per chunk ({_chunk_sizes(ctx.runs)}): mean over the chunk's updates, "
        "then mean (line) and standard deviation (band) across seeds."
    )
    rows = []
    for key, members in logged.items():
        bands = {}
        for m in members:
            tr = ctx.runs[m].training
            mean, std = tr[key].mean(1), tr[key].std(1)
            bands[m] = Band(tr["step"] / 1e3, mean, mean - std, mean + std)
            rows += [[m, key, int(s), float(v)] for s, v in zip(tr["step"], mean, strict=True)]
        file = f"figures/diagnostic_{key}.png"
        bands_figure(
            bands,
            ctx.styles,
            ctx.out_dir / file,
            title=DIAGNOSTICS[key],
            xlabel=STEPS_LABEL,
            ylabel=DIAGNOSTICS[key],
            markers=False,
        )
        ctx.md.image(DIAGNOSTICS[key], file)
    _csv(ctx.out_dir / "tables" / "diagnostics.csv", ["method", "name", "step", "mean"], rows)
    ctx.md.link("CSV", "tables/diagnostics.csv")
