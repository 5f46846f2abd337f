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

import argparse
import csv
import json
import re
import sys
import zipfile
from collections.abc import Sequence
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
from jaxogn.analysis.tables import markdown_table
from jaxogn.env import CAUSES
from jaxogn.task.params import AREA_HIGH, AREA_LOW, PAPER_REAL_WORLD_TARGETS, TaskParams

EPISODE_ARRAYS = ("return", "length", "success", "final_distance", "path_length", "cause")
TRAJECTORY_ARRAYS = ("positions", "yaw", "valid")
NAV_KEYS = ("sr", "spl", "dts", "return")
COST_KEYS = ("learning_params", "learning_macs", "eval_params", "eval_macs")
ALGOS = ("DQN", "TD3", "SAC")
REPRS = ("", "AmelPredDet", "AmelPredSto", "SPR", "Ni")
METHOD_RE = re.compile(r"^(DQN|TD3|SAC)(?:-(AmelPredDet|AmelPredSto|SPR|Ni))?(/TC)?$")

#: Fixed colours of the paper's methods, so a method looks the same in every report;
#: TC runs take a darker shade of their TS algorithm's hue, dashed, with an x marker.
PAPER_COLOURS = {
    "DQN": "tab:blue",
    "TD3": "tab:red",
    "SAC": "tab:green",
    "DQN/TC": "#0b2e59",
    "TD3/TC": "#6b0f0f",
    "SAC/TC": "#0d4d0d",
    "DQN-AmelPredDet": "tab:cyan",
    "TD3-AmelPredDet": "tab:pink",
    "SAC-AmelPredDet": "tab:olive",
    "DQN-AmelPredSto": "tab:purple",
    "TD3-AmelPredSto": "tab:orange",
    "SAC-AmelPredSto": "tab:brown",
    "TD3-SPR": "tab:gray",
    "SAC-SPR": "black",
    "TD3-Ni": "#d4a017",
}
OTHER_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02", "#a6761d")
MARKERS = {"": "o", "AmelPredDet": "s", "AmelPredSto": "^", "SPR": "D", "Ni": "v"}


class ReportError(ValueError):
    """Bad report input, with a one-line reason."""


@dataclass(frozen=True)
class Run:
    """One run directory, loaded.

    Attributes:
        path: the directory.  method: display name.  config: config.json.
        steps: checkpoint env steps per seed, ascending (C,).  files: their .npz files.
        mean_returns: per (seed, target, checkpoint) mean return over trials (S, 24, C).
        nav: step -> {'sr', 'spl', 'dts', 'return'} per-seed arrays (S,), from
            the evaluation lines of metrics.jsonl.
        cost: the complexity row of cost.json, or None.
    """

    path: Path
    method: str
    config: dict
    steps: np.ndarray
    files: tuple[Path, ...]
    mean_returns: np.ndarray
    nav: dict[int, dict[str, np.ndarray]]
    cost: dict | None

    def episodes(self, checkpoint: int = -1) -> dict[str, np.ndarray]:
        """All arrays of the evaluation file of ``checkpoint`` (an index into ``steps``)."""
        return _load_npz(self.files[checkpoint], None)


def load_run(path: Path) -> Run:
    """Load and check one run directory (raises ``ReportError`` with a one-line reason)."""
    path = Path(path)
    if not path.is_dir():
        raise ReportError(f"run directory {path} does not exist")
    config = _read_json(path / "config.json")
    if not isinstance(config, dict) or not isinstance(config.get("method"), str):
        raise ReportError(f"{path / 'config.json'} has no 'method' name")
    files = sorted((path / "eval").glob("step_*.npz"))
    if not files:
        raise ReportError(f"{path} has no evaluation files eval/step_<N>.npz")
    steps, returns, shape = [], [], None
    for f in files:
        data = _load_npz(f, ("return", "success", "step"))
        r = data["return"]
        if shape is None:
            shape = r.shape
        if r.ndim != 3 or r.shape != shape or data["success"].shape != shape:
            raise ReportError(
                f"{f}: 'return' and 'success' must be (seeds, targets, trials) "
                f"like the other checkpoints {shape}, got {r.shape}"
            )
        steps.append(int(data["step"]))
        returns.append(r.mean(axis=-1))
    seeds = config.get("num_seeds", shape[0])
    if seeds != shape[0]:
        raise ReportError(
            f"{path}: config.json says {seeds} seeds, the evaluations hold {shape[0]}"
        )
    order = np.argsort(steps)
    cost = (
        _read_json(path / "cost.json")
        if (path / "cost.json").exists()
        else _cost_from_config(config)
    )
    if cost is not None and not all(k in cost for k in COST_KEYS):
        raise ReportError(f"{path / 'cost.json'} must hold {', '.join(COST_KEYS)}")
    return Run(
        path=path,
        method=config["method"],
        config=config,
        steps=np.asarray(steps)[order],
        files=tuple(files[i] for i in order),
        mean_returns=np.stack(returns, axis=-1)[..., order],
        nav=_navigation_lines(path / "metrics.jsonl", shape[0]),
        cost=cost,
    )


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
) -> Path:
    """Write the report of ``run_dirs`` under ``out_dir``; returns the path of report.md.

    Args:
        run_dirs: run directories (one method each, method names unique).
        out_dir: output directory (created; existing report files are replaced).
        pairs: (X, Y) method pairs for the probability of improvement; default:
            TS vs TC and AmelPredSto vs vanilla per algorithm, where both runs exist.
        targets: target positions (m) of the trajectory figures, each matched to the
            nearest evaluation target; default: the paper's real-world targets.
        seed, reps: bootstrap seed and replications (``jaxogn.analysis.stats``).
        normaliser: method whose maximum mean return normalises the scores.
        trajectory_method: method of the trajectory figures (default: highest IQM).
        trajectory_seed: seed index whose trials are drawn.
    """
    if not run_dirs:
        raise ReportError("no run directories given")
    runs = sort_methods({r.method: r for r in _unique([load_run(p) for p in run_dirs])})
    pairs = default_pairs(list(runs)) if pairs is None else [tuple(p) for p in pairs]
    _check_choices(runs, pairs, reps, trajectory_method, trajectory_seed)
    out_dir = Path(out_dir)
    for sub in ("figures", "tables"):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
    ctx = _Context(
        runs, method_styles(list(runs)), families(list(runs)), out_dir, _Markdown(out_dir)
    )

    norm = stats.normalise({m: r.mean_returns for m, r in runs.items()}, reference=normaliser)
    final = {m: s[..., -1] for m, s in norm.scores.items()}
    ctx.md.heading(1, "jaxogn report")
    ctx.md.text(_runs_table(runs))
    _scores_section(ctx, norm, normaliser)
    agg = stats.aggregates(final, seed=seed, reps=reps)
    _aggregates_section(ctx, agg)
    _curves_section(ctx, stats.iqm_curves(norm.scores, seed=seed, reps=reps))
    lo = min(0.0, min(float(s.min()) for s in final.values()))
    hi = max(1.0, max(float(s.max()) for s in final.values()))
    taus = np.linspace(lo, hi, 101)
    _profiles_section(ctx, taus, stats.performance_profiles(final, taus, seed=seed, reps=reps))
    poi = stats.probability_of_improvement(final, pairs, seed=seed, reps=reps) if pairs else {}
    _improvement_section(ctx, poi)
    _navigation_section(ctx)
    best = max(agg, key=lambda m: agg[m].point[0])
    _trajectory_section(
        ctx, trajectory_method or best, trajectory_method is None, targets, trajectory_seed
    )
    _complexity_section(ctx)
    ctx.md.text(
        f"Bootstrap: {reps} stratified replications, seed {seed}, 95 % percentile "
        "intervals (rliable)."
    )
    return ctx.md.write("report.md")


def families(methods: Sequence[str]) -> dict[str, list[str]]:
    """Method groups of the figures, each only where its methods are present.

    Vanilla, AmelPredDet and AmelPredSto (TS observations, one per algorithm); the
    SOTA comparison (TD3/SAC vanilla, -AmelPredSto, -SPR, TD3-Ni) when an SPR or Ni run
    exists; TS vs TC when a TC run exists; 'Other' for methods in none of these.
    """
    parsed = {m: parse_method(m) for m in methods}
    groups = {
        "Vanilla": [m for m, p in parsed.items() if p and p[1:] == ("", False)],
        "AmelPredDet": [m for m, p in parsed.items() if p and p[1:] == ("AmelPredDet", False)],
        "AmelPredSto": [m for m, p in parsed.items() if p and p[1:] == ("AmelPredSto", False)],
    }
    if any(p and p[1] in ("SPR", "Ni") and not p[2] for p in parsed.values()):
        groups["SOTA comparison"] = [
            m
            for m, p in parsed.items()
            if p
            and p[0] in ("TD3", "SAC")
            and not p[2]
            and p[1] in ("", "AmelPredSto", "SPR", "Ni")
        ]
    if any(p and p[2] for p in parsed.values()):
        groups["TS vs TC"] = [m for m, p in parsed.items() if p and p[1] == ""]
    grouped = {m for members in groups.values() for m in members}
    groups["Other"] = [m for m in methods if m not in grouped]
    return {name: members for name, members in groups.items() if members}


def default_pairs(methods: Sequence[str]) -> list[tuple[str, str]]:
    """TS vs TC and AmelPredSto vs vanilla per algorithm, where both runs exist."""
    present = set(methods)
    candidates = [(a, f"{a}/TC") for a in ALGOS] + [(f"{a}-AmelPredSto", a) for a in ALGOS]
    return [(x, y) for x, y in candidates if x in present and y in present]


def parse_method(method: str) -> tuple[str, str, bool] | None:
    """'TD3-AmelPredSto' -> ('TD3', 'AmelPredSto', False); 'SAC/TC' -> ('SAC', '', True);
    None for a name outside the paper's naming scheme."""
    match = METHOD_RE.match(method)
    if match is None:
        return None
    algo, rep, tc = match.groups()
    return algo, rep or "", tc is not None


def sort_methods(items: dict) -> dict:
    """``items`` keyed by method, in the paper's order (algorithm, representation, TS
    before TC), unknown names last in alphabetical order."""

    def key(m):
        p = parse_method(m)
        return (1, 0, 0, 0, m) if p is None else (0, ALGOS.index(p[0]), p[2], REPRS.index(p[1]), m)

    return {m: items[m] for m in sorted(items, key=key)}


def method_styles(methods: Sequence[str]) -> dict[str, Style]:
    """A fixed style per paper method (colour, marker by representation, TC dashed);
    other names get the next free colour."""
    styles, extra = {}, iter(OTHER_COLOURS * (1 + len(methods) // len(OTHER_COLOURS)))
    for m in methods:
        p = parse_method(m)
        colour = PAPER_COLOURS.get(m) or next(extra)
        marker = "o" if p is None else "x" if p[2] else MARKERS[p[1]]
        styles[m] = Style(colour, "--" if p and p[2] else "-", marker)
    return styles


def main(argv: Sequence[str] | None = None) -> int:
    """``jaxogn report`` command line; returns the exit status (2 on bad input)."""
    parser = _Parser(prog="jaxogn report", description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", nargs="+", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=Path, default=Path("report"), help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    parser.add_argument("--normaliser", default="TD3", help="method whose max return normalises")
    parser.add_argument(
        "--pair",
        action="append",
        type=_pair,
        metavar="X:Y",
        help="probability-of-improvement pair (repeatable)",
    )
    parser.add_argument(
        "--target",
        action="append",
        type=_point,
        metavar="X,Y,Z",
        help="trajectory target position in m (repeatable)",
    )
    parser.add_argument("--method", help="method of the trajectory figures (default: best IQM)")
    parser.add_argument("--trajectory-seed", type=int, default=0, help="seed index drawn")
    try:
        args = parser.parse_args(argv)
        path = build_report(
            args.run_dirs,
            args.out,
            pairs=args.pair,
            targets=args.target,
            seed=args.seed,
            reps=args.reps,
            normaliser=args.normaliser,
            trajectory_method=args.method,
            trajectory_seed=args.trajectory_seed,
        )
    except (ValueError, OSError) as e:
        print(f"jaxogn report: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    print(path)
    return 0


# ---- loading ------------------------------------------------------------------------------


def _cost_from_config(config: dict) -> dict | None:
    """The complexity row of a run written by the train loop (None for other layouts)."""
    from jaxogn.analysis.cost import complexity
    from jaxogn.config import TrainConfig

    fields = TrainConfig.__dataclass_fields__
    try:
        return complexity(TrainConfig.from_dict({k: v for k, v in config.items() if k in fields}))
    except (KeyError, TypeError, ValueError):
        return None


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ReportError(f"{path} is missing") from None
    except (OSError, ValueError) as e:
        raise ReportError(f"{path} is not valid JSON: {e}") from None


def _load_npz(path: Path, keys: Sequence[str] | None) -> dict[str, np.ndarray]:
    """The arrays ``keys`` (None: all) of an evaluation file, checking the episode arrays."""
    try:
        with np.load(path, allow_pickle=False) as f:
            missing = [k for k in (*EPISODE_ARRAYS, "step") if k not in f.files]
            if missing:
                raise ReportError(f"{path} lacks arrays {', '.join(missing)}")
            return {k: f[k] for k in (f.files if keys is None else keys)}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        if isinstance(e, ReportError):
            raise
        raise ReportError(f"{path} is not a readable .npz file: {e}") from None


def _navigation_lines(path: Path, seeds: int) -> dict[int, dict[str, np.ndarray]]:
    """step -> per-seed SR, SPL, DTS and return from the eval lines of metrics.jsonl."""
    if not path.exists():
        raise ReportError(f"{path} is missing")
    out = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except ValueError as e:
            raise ReportError(f"{path}:{number} is not valid JSON: {e}") from None
        if record.get("kind") != "eval":
            continue
        try:
            values = {k: np.asarray(record[k], float) for k in NAV_KEYS}
            step = int(record["step"])
        except (KeyError, TypeError, ValueError):
            raise ReportError(
                f"{path}:{number}: an eval line needs step, {', '.join(NAV_KEYS)}"
            ) from None
        if any(v.shape != (seeds,) for v in values.values()):
            raise ReportError(f"{path}:{number}: eval metrics must list {seeds} seeds")
        out[step] = values
    return dict(sorted(out.items()))


def _unique(runs: list[Run]) -> list[Run]:
    seen = {}
    for r in runs:
        if r.method in seen:
            raise ReportError(f"runs {seen[r.method]} and {r.path} are both {r.method!r}")
        seen[r.method] = r.path
    return runs


# ---- report sections ----------------------------------------------------------------------


@dataclass(frozen=True)
class _Context:
    """What every report section needs: runs by method, styles, families, output."""

    runs: dict[str, Run]
    styles: dict[str, Style]
    groups: dict[str, list[str]]
    out_dir: Path
    md: _Markdown


def _check_choices(runs, pairs, reps, trajectory_method, trajectory_seed) -> None:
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


def _scores_section(ctx: _Context, norm: stats.Normalisation, normaliser: str) -> None:
    tasks = next(iter(ctx.runs.values())).mean_returns.shape[1]
    if norm.reference is None:
        ctx.md.text(
            f"**No {normaliser} run is present:** scores are normalised by the maximum "
            f"per-(seed, target) mean return over *all* runs, {norm.normaliser:.3f}."
        )
    elif norm.offset == 0.0:
        ctx.md.text(
            f"Scores: per (seed, target) mean return over the trials, divided by "
            f"{norm.normaliser:.3f}, the maximum reached by {norm.reference} at any "
            f"checkpoint. Runs are seeds, tasks are the {tasks} targets."
        )
    else:
        ctx.md.text(
            f"Scores: the maximum mean return of {norm.reference} ({norm.normaliser:.3f}) "
            f"is not positive, so dividing by it (the paper's normalisation) would flip "
            f"the order; scores are min-max scaled instead, (R - {norm.offset:.3f}) / "
            f"({norm.normaliser:.3f} - {norm.offset:.3f}), with {norm.offset:.3f} the "
            f"minimum over all runs. Runs are seeds, tasks are the {tasks} targets."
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


def _aggregates_section(ctx: _Context, agg: dict[str, stats.Estimate]) -> None:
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


def _curves_section(ctx: _Context, curves: dict[str, stats.Estimate]) -> None:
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


def _profiles_section(ctx: _Context, taus: np.ndarray, profiles: dict[str, stats.Estimate]) -> None:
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


def _improvement_section(ctx: _Context, poi: dict[tuple[str, str], stats.Estimate]) -> None:
    ctx.md.heading(2, "Probability of improvement")
    if not poi:
        ctx.md.text(
            "No pair of runs to compare (TS vs TC or AmelPredSto vs vanilla of one "
            "algorithm); name pairs with `--pair X:Y`."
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


def _navigation_section(ctx: _Context) -> None:
    """SR/SPL/DTS curves per family, the last-checkpoint table and termination causes."""
    ctx.md.heading(2, "Navigation metrics")
    nav = {m: _nav_curves(r) for m, r in ctx.runs.items() if r.nav}
    if nav:
        ctx.md.text(
            "Mean (line) and standard deviation (band, ddof 0) across seeds of the "
            "success rate (SR), success weighted by path length (SPL) and distance to "
            "success (DTS)."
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
                [m, f"{step:,}", *(f.format(*v[2 * i : 2 * i + 2]) for i, f in enumerate(formats))]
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


def _trajectory_section(ctx: _Context, method: str, best: bool, targets, seed: int) -> None:
    ctx.md.heading(2, "Trajectories")
    files = _trajectories(ctx.runs[method], targets, seed, ctx.out_dir)
    ctx.md.text(
        f"{method} ({'highest IQM' if best else 'chosen'}), seed {seed}, last checkpoint: "
        "every trial towards each target; top (x, y) and side (x, z) views, flight area "
        "(blue box), goal zone (green ring) and risk zone (pink disk)."
    )
    for caption, file in files:
        ctx.md.image(caption, file)


def _complexity_section(ctx: _Context) -> None:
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
        [[r[0], *(f"{v:,}" for v in r[1:])] for r in rows],
    )
    _csv(ctx.out_dir / "tables" / "complexity.csv", ["method", *COST_KEYS], rows)
    ctx.md.link("CSV", "tables/complexity.csv")


# ---- tables and curves --------------------------------------------------------------------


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


def _runs_table(runs: dict[str, Run]) -> str:
    rows = []
    for m, r in runs.items():
        cfg = r.config
        rows.append(
            [
                m,
                f"`{r.path}`",
                r.mean_returns.shape[0],
                f"{int(r.steps[-1]):,}",
                ", ".join(f"{int(s):,}" for s in r.steps),
                cfg.get("preset", "?"),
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
    task = TaskParams()
    arena = Arena(
        np.asarray(AREA_LOW),
        np.asarray(AREA_HIGH),
        float(task.d_risk),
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
            f"{run.method}, seed {seed}, step {step:,}: target {k} {where}, "
            f"SR {100 * success.mean():.0f} % of {success.size} trials"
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
        )
        files.append((f"Trajectories towards target {k} {where}", file))
    return files


# ---- output helpers -----------------------------------------------------------------------


def _ci(point, low, high) -> str:
    return f"{float(point):.3f} [{float(low):.3f}, {float(high):.3f}]"


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _csv(path: Path, header: list[str], rows: list[list]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row in rows:
            writer.writerow([f"{v:.6g}" if isinstance(v, float | np.floating) else v for v in row])


class _Markdown:
    """Accumulates report.md blocks; links are relative to ``out_dir``."""

    def __init__(self, out_dir: Path):
        self.out_dir = out_dir
        self.blocks: list[str] = []

    def heading(self, level: int, text: str) -> None:
        self.blocks.append("#" * level + " " + text)

    def text(self, text: str) -> None:
        self.blocks.append(text)

    def table(self, header: list[str], rows: list[list]) -> None:
        self.blocks.append(markdown_table(header, rows))

    def image(self, alt: str, file: str) -> None:
        self.blocks.append(f"![{alt}]({file})")

    def link(self, text: str, file: str) -> None:
        self.blocks.append(f"[{text}]({file})")

    def write(self, name: str) -> Path:
        path = self.out_dir / name
        path.write_text("\n\n".join(self.blocks) + "\n")
        return path


class _Parser(argparse.ArgumentParser):
    """argparse that raises ``ReportError`` instead of printing usage and exiting."""

    def error(self, message):
        raise ReportError(message)


def _pair(text: str) -> tuple[str, str]:
    parts = text.split(":")
    if len(parts) != 2 or not all(parts):
        raise argparse.ArgumentTypeError(f"a pair is X:Y, got {text!r}")
    return parts[0], parts[1]


def _point(text: str) -> tuple[float, float, float]:
    try:
        x, y, z = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a target is X,Y,Z in m, got {text!r}") from None
    return x, y, z


if __name__ == "__main__":
    sys.exit(main())
