"""``jaxogn grid``: every configuration of the paper, trained, evaluated and reported."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxogn.analysis.runs import ReportError  # not .report: training needs no rliable
from jaxogn.cli.flags import (
    EXIT_USAGE,
    add_cache_flag,
    add_devices_flag,
    add_run_flags,
    add_task_flag,
    eval_chunks_help,
    parse_eval_chunks,
    preset_help,
    run_overrides,
)
from jaxogn.config import PRESETS, ConfigError, task_preset
from jaxogn.experiment.grid import grid_configs, run_grid
from jaxogn.experiment.rundir import RunDirError

DESCRIPTION = "Train and evaluate every configuration of the paper, then write the report."


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxogn grid", description=DESCRIPTION)
    p.add_argument("--preset", choices=PRESETS, default="paper", help=preset_help())
    add_task_flag(p)
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="grid directory (default: runs/grid-<preset>, -<task> for a variant)",
    )
    p.add_argument(
        "--only",
        default=None,
        help="comma-separated methods, e.g. td3,sac-tc (default: every method)",
    )
    add_run_flags(p)
    p.add_argument("--eval-chunks", default=None, help=eval_chunks_help())
    p.add_argument(
        "--reps", type=int, default=2000, help="bootstrap replications (default %(default)s)"
    )
    add_devices_flag(p)
    add_cache_flag(p)
    p.add_argument("--no-report", action="store_true", help="train and evaluate only")
    p.add_argument("--resume", action="store_true", help="continue an existing grid")
    p.add_argument("--force", action="store_true", help="overwrite an existing grid")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def _suffix(task: str) -> str:
    return "" if task == "paper" else f"-{task}"


def main(argv: list[str] | None = None) -> int:
    """``jaxogn grid --preset paper [--out DIR] [--only M,...] [--seeds N] [--steps N]``."""
    args = build_parser().parse_args(argv)
    try:
        overrides = run_overrides(args)
        overrides["task"] = task_preset(args.task)
        eval_chunks = parse_eval_chunks(args.eval_chunks)
        if eval_chunks is not None:
            overrides["eval_chunks"] = eval_chunks
        configs = grid_configs(
            args.preset, args.only.split(",") if args.only else None, **overrides
        )
        run_grid(
            configs,
            args.out or Path("runs") / f"grid-{args.preset}{_suffix(args.task)}",
            resume=args.resume,
            force=args.force,
            progress=not args.no_progress,
            report=not args.no_report,
            reps=args.reps,
        )
    except (ConfigError, RunDirError, ReportError) as e:
        print(f"jaxogn grid: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    return 0
