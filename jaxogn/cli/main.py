"""Train, evaluate, export and report the jaxogn object-goal navigation agents.

    jaxogn train [--algo td3 --repr amelpred-sto --obs ts --preset paper --task paper ...]
    jaxogn train --env gymnax:Pendulum-v1 --algo td3 --repr amelpred-sto --preset smoke
    jaxogn eval RUN_DIR_OR_CHECKPOINT [--task wind]
    jaxogn export RUN_DIR_OR_CHECKPOINT --format onnx|npz --out FILE
    jaxogn grid --preset paper [--task paper]
    jaxogn report [LABEL=]RUN_DIR... --out DIR
    jaxogn cost
    jaxogn bench [--quick]
    jaxogn render EVAL_NPZ --out flight.gif

Invalid input exits with status 2 and a one-line reason, before any compilation.
Ctrl-C during ``jaxogn train`` exits with status 130 and one line: what was saved and
the command that resumes it.
"""

from __future__ import annotations

import argparse
import functools
import os
import shlex
import sys
from pathlib import Path

from jaxogn.cli import compile_cache
from jaxogn.cli.config_flags import add_config_file_flags, config_json, train_config
from jaxogn.cli.export import add_export_parser
from jaxogn.cli.flags import (
    EXIT_INTERRUPTED,
    EXIT_USAGE,
    UsageError,
    add_cache_flag,
    add_config_flags,
    add_devices_flag,
    add_task_flag,
    positive_int,
)
from jaxogn.config import ConfigError


def default_run_dir(config, task: str = "paper") -> Path:
    """runs/<method>-<preset>, with -<task> for a task variant and the env first for
    other envs than OGN (runs/gymnax-pendulum-v1-td3-amelpredsto-smoke)."""
    name = f"{config.method_id.slug}-{config.preset}"
    if task != "paper":
        name += f"-{task}"
    if config.env != "ogn":
        name = config.env.lower().replace(":", "-").replace("@", "-") + "-" + name
    return Path("runs") / name


def cmd_train(args) -> int:
    from jaxogn.experiment import runner
    from jaxogn.training.sweep import parse_sweep

    config = train_config(args, args.parser)
    if args.print_config:
        print(config_json(config))
        return 0
    sweep = parse_sweep(args.sweep) if args.sweep else None
    out = Path(args.out) if args.out else default_run_dir(config, args.task)
    tracking = _tracking(args.log, out, config)
    try:
        _, records = runner.run(
            config,
            out,
            resume=args.resume,
            force=args.force,
            checkpoint_every=args.checkpoint_every,
            checkpoint_minutes=args.checkpoint_minutes,
            progress=not args.no_progress,
            devices=args.devices,
            sweep=sweep,
            on_record=tracking,
        )
    except runner.Interrupted as e:
        tracking.close()
        print(interrupted_line(e, out, config.chunk_steps, args.argv), file=sys.stderr)
        sys.stdout.flush()
        sys.stderr.flush()
        # The block, evaluation or compilation in flight is abandoned, not awaited.
        os._exit(EXIT_INTERRUPTED)
    finally:
        tracking.close()
    evals = [r for r in records if r["kind"] == "eval"]
    if evals and sweep is None:
        from jaxogn.training.environments import evaluation_class

        print(format_eval(config.method, evals[-1], evaluation_class(config).headline))
    print(f"run directory: {out}")
    return 0


def _tracking(log: str, out: Path, config):
    """The ``--log`` writers of a run into ``out`` (``UsageError`` for a bad value)."""
    from jaxogn.experiment.tracking import Tracking, TrackingError, parse_log

    try:
        writers = parse_log(log)
    except TrackingError as e:
        raise UsageError(str(e)) from None
    return Tracking(out, writers, config.to_dict(), config.chunk_steps)


def resume_command(argv: list[str], out: Path) -> str:
    """The ``jaxogn train`` command line that continues the run of ``argv`` in ``out``."""
    args = [a for a in argv if a != "--force"]
    if not any(a == "--out" or a.startswith("--out=") for a in args):
        args += ["--out", str(out)]
    if "--resume" not in args:
        args.append("--resume")
    return "jaxogn " + shlex.join(args)


def interrupted_line(e, out: Path, chunk_steps: int, argv: list[str]) -> str:
    """The one line printed on Ctrl-C: what is kept, what is lost, how to resume.
    ``e``: the runner's ``Interrupted`` (last checkpointed chunk, steps of the next in a
    partial checkpoint, chunk running)."""
    saved, partial = e.saved or 0, e.partial
    step = saved * chunk_steps + partial
    part = f"{partial} steps of chunk {saved + 1}"
    if saved and partial:
        kept = f"kept chunks 1-{saved} and {part} of {e.chunks} (step {step}) in {out}"
    elif saved:
        kept = f"kept chunks 1-{saved} of {e.chunks} (step {step}) in {out}"
    elif partial:
        kept = f"kept {part} of {e.chunks} (step {step}) in {out}"
    else:
        kept = f"no checkpoint yet in {out}"
    rest = "the rest of " if partial else ""
    if e.chunk <= saved:
        lost = "nothing lost"
    elif e.chunk == saved + 1:
        lost = f"lost {rest}the unfinished chunk {e.chunk}"
    else:
        lost = f"lost {rest}chunks {saved + 1}-{e.chunk} (the last unfinished)"
    return f"jaxogn train: interrupted: {kept}, {lost}; resume with: {resume_command(argv, out)}"


def format_eval(method: str, record: dict, headline) -> str:
    """One evaluation record as 'METHOD @ step N: SR mean +/- std, ...' over seeds, for
    the ``(key, label, format)`` fields of the run's ``Evaluation.headline``."""
    import numpy as np

    parts = [
        f"{label} {np.mean(record[key]):.3f} +/- {np.std(record[key]):.3f}"
        for key, label, _ in headline
    ]
    return f"{method} @ step {record['step']}: " + ", ".join(parts)


def cmd_eval(args) -> int:
    import json

    from jaxogn.experiment import runner

    path = Path(args.checkpoint)
    chunk = None
    if path.parent.name == "checkpoints":
        if not path.name.isdigit():
            raise UsageError(
                f"{args.checkpoint}: a checkpoint is RUN/checkpoints/N with N a chunk number "
                f"(saved: {', '.join(_saved_chunks(path.parent)) or 'none'}), or give RUN alone"
            )
        chunk, path = int(path.name), path.parent.parent
    if not (path / "config.json").exists():
        raise UsageError(f"{args.checkpoint}: not a run directory or checkpoint (no config.json)")
    if args.out:
        _check_writable(Path(args.out))
    trainer, state, chunk = runner.restore(path, chunk, devices=args.devices)
    changes = {}
    if args.trials is not None:
        changes["eval_trials"] = args.trials
    if args.task is not None:
        from jaxogn.config import task_preset

        changes["variants"] = task_preset(args.task)
    if changes:
        trainer = runner.reconfigured(trainer, f"--task {args.task}", **changes)
    results = trainer.evaluate(state)
    step = chunk * trainer.config.chunk_steps
    record = runner.eval_record(trainer, results, chunk, step)
    print(format_eval(trainer.config.method, record, trainer.evaluation.headline))
    if args.out:
        import numpy as np

        try:
            np.savez_compressed(args.out, **runner.eval_arrays(trainer, results, step))
            Path(str(args.out) + ".json").write_text(json.dumps(record) + "\n")
        except OSError as e:
            raise UsageError(
                f"cannot write {args.out} ({e.strerror or type(e).__name__})"
            ) from None
        print(f"wrote {args.out}")
    return 0


def _check_writable(out: Path) -> None:
    """``UsageError`` unless ``out``'s folder exists and may be written (before the
    slow part of a command)."""
    from jaxogn.export import ExportError, check_writable

    try:
        check_writable(out)
    except ExportError as e:
        raise UsageError(str(e)) from None


def _saved_chunks(checkpoints: Path) -> list[str]:
    return sorted((p.name for p in checkpoints.glob("*") if p.name.isdigit()), key=int)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxogn", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser(
        "train",
        help="train one configuration (all seeds at once)",
        description="Train one configuration, all seeds at once, into a run directory "
        "(Ctrl-C stops it resumably).",
    )
    add_config_flags(p)
    add_config_file_flags(p)
    p.add_argument("--out", default=None, help="run directory (default: runs/<method>-<preset>)")
    p.add_argument(
        "--sweep",
        default=None,
        metavar="NAME=V1,V2,...[;NAME=...]",
        help="train every value of lr, repr_lr, tau, repr_tau, repr_coef or gamma "
        "in one compiled program, a run directory per value (default: no sweep)",
    )
    p.add_argument(
        "--log",
        default="jsonl",
        metavar="jsonl,csv,tensorboard,wandb",
        help="where the metrics go besides metrics.jsonl (always written): csv "
        "(scalars.csv), tensorboard (event files in tensorboard/), wandb (a W&B run; "
        "WANDB_MODE=offline keeps it local) (default %(default)s)",
    )
    p.set_defaults(func=cmd_train, parser=p)

    p = sub.add_parser(
        "eval",
        help="evaluate a checkpoint with the 24 x trials protocol",
        description="Evaluate a checkpoint on every target with the protocol's trials.",
    )
    p.add_argument("checkpoint", help="run directory (latest checkpoint) or RUN/checkpoints/N")
    p.add_argument(
        "--trials",
        type=positive_int,
        default=None,
        help="episodes per target and seed (default: the run's eval_trials)",
    )
    add_task_flag(p, default=None)
    add_devices_flag(p)
    add_cache_flag(p)
    p.add_argument(
        "--out", default=None, help="write the per-episode arrays to this .npz (default: none)"
    )
    p.set_defaults(func=cmd_eval)

    add_export_parser(sub)
    for name, help_text in DELEGATED.items():  # parsed by their own modules (see main)
        sub.add_parser(name, help=help_text)
    return parser


#: Subcommands with their own argument parsers (``main(argv)`` in ``jaxogn.cli.<name>``,
#: or the checkout's ``benchmarks`` package for bench): name -> help.
DELEGATED = {
    "grid": "train and evaluate every configuration of the paper, then report",
    "report": "write statistics, figures and report.md from run directories",
    "cost": "print the complexity table (parameters and MACs) of every method",
    "render": "replay an evaluated flight through MuJoCo's renderer",
    "bench": "run the benchmark suite (jaxogn bench, from a source checkout)",
}


def _delegated_main(name: str):
    """The ``main(argv)`` of subcommand ``name`` (imported on demand: each pulls in its
    own dependencies, e.g. matplotlib for report, MuJoCo for render)."""
    if name == "grid":
        from jaxogn.cli import grid as module
    elif name == "report":
        from jaxogn.cli import report as module
    elif name == "cost":
        from jaxogn.cli import cost as module
    elif name == "render":
        from jaxogn.cli import render as module
    else:
        return functools.partial(_benchmarks_main().main, prog="jaxogn bench")
    return module.main


def package_parent() -> Path:
    """The folder that holds the ``jaxogn`` package (a checkout's root when editable)."""
    return Path(__file__).resolve().parents[2]


def _benchmarks_main():
    """The ``benchmarks.__main__`` module of a source checkout, loaded from its folder.

    The benchmarks are a checkout's tool, not part of the wheel (they compare against
    Stable-Baselines3 and crazyflow and write into the repository), so ``jaxogn bench``
    looks for ``benchmarks/`` in the working directory, then beside the ``jaxogn``
    package (an editable install of a checkout), and loads it as the package
    ``benchmarks`` from that folder; ``sys.path`` is left as it is."""
    import importlib
    import importlib.util

    roots = (Path.cwd(), package_parent())
    folder = next(
        (r / "benchmarks" for r in roots if (r / "benchmarks" / "__main__.py").is_file()), None
    )
    if folder is None:
        raise UsageError(
            "jaxogn bench runs the benchmarks/ folder of a jaxogn source checkout (it is not "
            "in the wheel): run it from a checkout, or install one with pip install -e ."
        )
    loaded = getattr(sys.modules.get("benchmarks"), "__file__", None)
    if loaded is None or Path(loaded).resolve().parent != folder.resolve():
        for name in [n for n in sys.modules if n == "benchmarks" or n.startswith("benchmarks.")]:
            del sys.modules[name]  # another folder's benchmarks (or none): load this one
        spec = importlib.util.spec_from_file_location(
            "benchmarks", folder / "__init__.py", submodule_search_locations=[str(folder)]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules["benchmarks"] = module
        spec.loader.exec_module(module)
    return importlib.import_module("benchmarks.__main__")


def main(argv: list[str] | None = None) -> int:
    from jaxogn.training.distributed import initialize_distributed

    initialize_distributed()  # multi-host when the standard variables are set
    argv = sys.argv[1:] if argv is None else list(argv)
    compile_cache.configure(argv)
    if argv and argv[0] in DELEGATED:
        try:
            return _delegated_main(argv[0])(argv[1:])
        except UsageError as e:
            print(f"jaxogn {argv[0]}: error: {e}", file=sys.stderr)
            return EXIT_USAGE
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse prints its one-line reason and exits 2
        return int(e.code or 0)
    args.argv = argv
    from jaxogn.experiment.rundir import RunDirError

    try:
        return args.func(args)
    except (ConfigError, UsageError, RunDirError, FileNotFoundError) as e:
        print(f"jaxogn {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:  # outside the train loop
        print(f"jaxogn {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
