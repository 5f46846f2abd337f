"""``jaxogn grid``: every configuration of the paper, trained and evaluated, then reported.

The paper's grid (15 configurations, ``PAPER_GRID``): DQN, TD3 and SAC each vanilla,
with AmelPredDet and with AmelPredSto on O_TS; the three vanilla algorithms on O_TC;
TD3-SPR, SAC-SPR and TD3-Ni. Each configuration trains all its seeds in one compiled
program into ``OUT/<method>/``; configurations run one after another (their networks
and observation sizes differ, so they do not share one program), finished ones are
skipped on ``--resume`` and an interrupted one continues from its last checkpoint.
The report (``jaxogn.analysis.report``) is written to ``OUT/report/``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from jaxogn.config import PRESETS, ConfigError, TrainConfig, make_config

#: (algorithm, representation, observation) of every configuration in the paper.
PAPER_GRID = (
    ("dqn", "none", "ts"),
    ("dqn", "amelpred-det", "ts"),
    ("dqn", "amelpred-sto", "ts"),
    ("td3", "none", "ts"),
    ("td3", "amelpred-det", "ts"),
    ("td3", "amelpred-sto", "ts"),
    ("sac", "none", "ts"),
    ("sac", "amelpred-det", "ts"),
    ("sac", "amelpred-sto", "ts"),
    ("dqn", "none", "tc"),
    ("td3", "none", "tc"),
    ("sac", "none", "tc"),
    ("td3", "spr", "ts"),
    ("sac", "spr", "ts"),
    ("td3", "ni", "ts"),
)


def run_dir_name(config: TrainConfig) -> str:
    """'TD3-AmelPredSto' -> 'td3-amelpredsto', 'SAC/TC' -> 'sac-tc'."""
    return config.method.lower().replace("/", "-")


def grid_configs(
    preset: str = "paper", only: list[str] | None = None, **overrides
) -> list[TrainConfig]:
    """The grid's configs with run-field overrides; ``only`` keeps methods by name
    (case-insensitive, e.g. ['TD3', 'sac-amelpredsto'])."""
    configs = [make_config(a, r, preset, observation=o, **overrides) for a, r, o in PAPER_GRID]
    if only:
        wanted = {w.lower().replace("/", "-") for w in only}
        unknown = wanted - {run_dir_name(c) for c in configs}
        if unknown:
            names = ", ".join(run_dir_name(c) for c in configs)
            raise ConfigError(
                f"unknown grid method(s) {', '.join(sorted(unknown))}; choose from {names}"
            )
        configs = [c for c in configs if run_dir_name(c) in wanted]
    return configs


def _finished(run: Path, config: TrainConfig) -> bool:
    from jaxogn.experiment.rundir import RunDir

    if not (run / "config.json").exists():
        return False
    records = RunDir(run, config, resume=True, writer=False).records()
    return any(r["kind"] == "chunk" and r["chunk"] == config.num_chunks for r in records)


def run_grid(
    configs: list[TrainConfig],
    out: Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: bool = True,
    report: bool = True,
    reps: int = 2000,
    log=print,
    devices: int | None = None,
) -> Path | None:
    """Train every config into ``out/<method>/`` and write ``out/report/``.

    Each configuration's seeds are sharded over ``devices`` devices (default: all).

    Returns the path of report.md (None when ``report`` is False).
    """
    from jaxogn.analysis.report import build_report
    from jaxogn.experiment import runner

    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if force:
            shutil.rmtree(out)
        elif not resume:
            raise ConfigError(
                f"{out} already holds a grid; pass --resume to continue it or "
                "--force to overwrite it"
            )
    out.mkdir(parents=True, exist_ok=True)
    started, done_times = time.perf_counter(), []
    for i, config in enumerate(configs, start=1):
        run = out / run_dir_name(config)
        eta = ""
        if done_times:
            left = (len(configs) - i + 1) * sum(done_times) / len(done_times)
            eta = f", ETA {time.strftime('%H:%M:%S', time.gmtime(left))}"
        if _finished(run, config):
            log(f"[grid {i}/{len(configs)}] {config.method}: finished, skipped")
            continue
        log(f"[grid {i}/{len(configs)}] {config.method}{eta}")
        t0 = time.perf_counter()
        runner.run(
            config, run, resume=(run / "config.json").exists(), progress=progress, devices=devices
        )
        done_times.append(time.perf_counter() - t0)
        log(f"[grid {i}/{len(configs)}] {config.method}: {done_times[-1]:.1f} s")
    log(f"[grid] {len(configs)} configurations in {time.perf_counter() - started:.0f} s")
    if not report:
        return None
    path = build_report([out / run_dir_name(c) for c in configs], out / "report", reps=reps)
    log(f"[grid] report: {path}")
    return path


def main(argv: list[str] | None = None) -> int:
    """``jaxogn grid --preset paper [--out DIR] [--only M,...] [--seeds N] [--steps N]``."""
    from jaxogn.analysis.report import ReportError
    from jaxogn.cli.main import RUN_FLAGS
    from jaxogn.experiment.rundir import RunDirError

    p = argparse.ArgumentParser(prog="jaxogn grid", description=__doc__.split("\n")[0])
    p.add_argument("--preset", choices=PRESETS, default="paper")
    p.add_argument("--out", type=Path, default=None, help="grid directory (runs/grid-<preset>)")
    p.add_argument("--only", default=None, help="comma-separated methods, e.g. td3,sac-tc")
    for flag, (_, kind) in RUN_FLAGS.items():
        p.add_argument("--" + flag.replace("_", "-"), type=kind, default=None)
    p.add_argument("--eval-chunks", default=None, help="comma-separated chunks to evaluate")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--devices", type=int, default=None, help="devices (default: all visible)")
    p.add_argument("--no-report", action="store_true")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--force", action="store_true")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    overrides = {
        field: getattr(args, flag)
        for flag, (field, _) in RUN_FLAGS.items()
        if getattr(args, flag) is not None
    }
    if args.eval_chunks:
        try:
            overrides["eval_chunks"] = tuple(int(c) for c in args.eval_chunks.split(",") if c)
        except ValueError:
            print(
                f"jaxogn grid: error: --eval-chunks must be integers, got {args.eval_chunks!r}",
                file=sys.stderr,
            )
            return 2
    try:
        configs = grid_configs(
            args.preset, args.only.split(",") if args.only else None, **overrides
        )
        run_grid(
            configs,
            args.out or Path("runs") / f"grid-{args.preset}",
            resume=args.resume,
            force=args.force,
            progress=not args.no_progress,
            report=not args.no_report,
            reps=args.reps,
        )
    except (ConfigError, RunDirError, ReportError) as e:
        print(f"jaxogn grid: error: {e}", file=sys.stderr)
        return 2
    return 0
