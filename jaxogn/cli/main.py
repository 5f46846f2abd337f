"""The ``jaxogn`` command line.

    jaxogn train [--algo td3 --repr amelpred-sto --obs ts --preset paper ...]
    jaxogn eval RUN_DIR_OR_CHECKPOINT
    jaxogn grid --preset paper
    jaxogn report RUN_DIRS... --out DIR
    jaxogn cost
    jaxogn bench [--quick]
    jaxogn render EVAL_NPZ --out flight.gif

Invalid input exits with status 2 and a one-line reason, before any compilation.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxogn.config import ALGOS, BACKENDS, OBSERVATIONS, PRESETS, REPRS, ConfigError

EXIT_USAGE = 2


class UsageError(ValueError):
    """Bad command-line input (exit status 2)."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return value


#: Run fields settable from the command line: flag -> (TrainConfig field, type).
RUN_FLAGS = {
    "seeds": ("num_seeds", _positive_int),
    "seed": ("seed", _nonneg_int),
    "steps": ("total_steps", _positive_int),
    "num_envs": ("num_envs", _positive_int),
    "chunk_steps": ("chunk_steps", _positive_int),
    "learning_starts": ("learning_starts", _nonneg_int),
    "buffer_size": ("buffer_capacity", _positive_int),
    "eval_trials": ("eval_trials", _positive_int),
}
AGENT_FLAGS = {"batch_size": ("batch_size", _positive_int), "lr": ("lr", _positive_float)}


def add_config_flags(p: argparse.ArgumentParser, *, single: bool = True) -> None:
    """Flags that select and override a configuration."""
    if single:
        p.add_argument("--algo", choices=ALGOS, default="td3", help="RL algorithm")
        p.add_argument("--repr", choices=REPRS, default="amelpred-sto", help="state representation")
        p.add_argument(
            "--obs",
            choices=OBSERVATIONS,
            default="ts",
            help="observation: target sensors (ts) or target coordinates (tc)",
        )
    p.add_argument("--preset", choices=PRESETS, default="paper", help="run preset")
    p.add_argument("--backend", choices=BACKENDS, default="analytic", help="physics backend")
    for flag, (_, kind) in {**RUN_FLAGS, **AGENT_FLAGS}.items():
        p.add_argument("--" + flag.replace("_", "-"), type=kind, default=None)
    p.add_argument(
        "--eval-chunks",
        default=None,
        help="comma-separated chunks after which to evaluate (default: preset's)",
    )
    p.add_argument(
        "--checkpoint-every", type=_positive_int, default=5, help="chunks between checkpoints"
    )
    p.add_argument(
        "--devices",
        type=_positive_int,
        default=None,
        help="devices to shard the seeds over (default: all visible)",
    )
    p.add_argument("--resume", action="store_true", help="continue an existing run")
    p.add_argument("--force", action="store_true", help="overwrite an existing run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args, algo: str, repr_kind: str, observation: str):
    """Resolve a ``TrainConfig`` from parsed flags (raises ConfigError)."""
    from jaxogn.config import make_config

    run = {
        field: getattr(args, flag)
        for flag, (field, _) in RUN_FLAGS.items()
        if getattr(args, flag) is not None
    }
    agent = {
        field: getattr(args, flag)
        for flag, (field, _) in AGENT_FLAGS.items()
        if getattr(args, flag) is not None
    }
    if args.eval_chunks is not None:
        try:
            run["eval_chunks"] = tuple(int(c) for c in args.eval_chunks.split(",") if c)
        except ValueError:
            raise ConfigError(f"--eval-chunks must be integers, got {args.eval_chunks!r}") from None
    return make_config(
        algo,
        repr_kind,
        args.preset,
        agent=agent,
        observation=observation,
        backend=args.backend,
        **run,
    )


def default_run_dir(config) -> Path:
    slug = config.method.lower().replace("/", "-")
    return Path("runs") / f"{slug}-{config.preset}"


def cmd_train(args) -> int:
    from jaxogn.experiment import runner
    from jaxogn.training.sweep import parse_sweep

    config = config_from_args(args, args.algo, args.repr, args.obs)
    sweep = parse_sweep(args.sweep) if args.sweep else None
    out = Path(args.out) if args.out else default_run_dir(config)
    _, records = runner.run(
        config,
        out,
        resume=args.resume,
        force=args.force,
        checkpoint_every=args.checkpoint_every,
        progress=not args.no_progress,
        devices=args.devices,
        sweep=sweep,
    )
    evals = [r for r in records if r["kind"] == "eval"]
    if evals and sweep is None:
        print(format_eval(config.method, evals[-1]))
    print(f"run directory: {out}")
    return 0


def format_eval(method: str, record: dict) -> str:
    import numpy as np

    parts = [
        f"{name} {np.mean(record[key]):.3f} +/- {np.std(record[key]):.3f}"
        for name, key in (("SR", "sr"), ("SPL", "spl"), ("DTS", "dts"), ("return", "return"))
    ]
    return f"{method} @ step {record['step']}: " + ", ".join(parts)


def cmd_eval(args) -> int:
    import json

    from jaxogn.experiment import runner

    path = Path(args.checkpoint)
    chunk = None
    if path.parent.name == "checkpoints":
        chunk, path = int(path.name), path.parent.parent
    if not (path / "config.json").exists():
        raise UsageError(f"{args.checkpoint}: not a run directory or checkpoint (no config.json)")
    trainer, state, chunk = runner.restore(path, chunk, devices=args.devices)
    if args.trials is not None:
        import dataclasses

        from jaxogn.training.trainer import make_train

        trainer = make_train(dataclasses.replace(trainer.config, eval_trials=args.trials))
    results = trainer.evaluate(state)
    step = chunk * trainer.config.chunk_steps
    record = runner.eval_record(trainer, results, chunk, step)
    print(format_eval(trainer.config.method, record))
    if args.out:
        import numpy as np

        np.savez_compressed(args.out, **runner.eval_arrays(trainer, results, step))
        Path(str(args.out) + ".json").write_text(json.dumps(record) + "\n")
        print(f"wrote {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxogn", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train one configuration (all seeds at once)")
    add_config_flags(p)
    p.add_argument("--out", default=None, help="run directory (default: runs/<method>-<preset>)")
    p.add_argument(
        "--sweep",
        default=None,
        metavar="NAME=V1,V2,...[;NAME=...]",
        help="train every value of lr, repr_lr, tau, repr_tau, repr_coef or gamma "
        "in one compiled program, a run directory per value",
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("eval", help="evaluate a checkpoint with the 24 x trials protocol")
    p.add_argument("checkpoint", help="run directory (latest checkpoint) or RUN/checkpoints/N")
    p.add_argument("--trials", type=_positive_int, default=None)
    p.add_argument("--devices", type=_positive_int, default=None)
    p.add_argument("--out", default=None, help="write the per-episode arrays to this .npz")
    p.set_defaults(func=cmd_eval)

    for name, _, help_text in DELEGATED:  # parsed by their own modules (see main)
        sub.add_parser(name, help=help_text)
    return parser


#: Subcommands with their own argument parsers: (name, module with main(argv), help).
DELEGATED = (
    (
        "grid",
        "jaxogn.experiment.grid",
        "train and evaluate every configuration of the paper, then report",
    ),
    ("report", "jaxogn.analysis.report", "statistics, figures and report.md from run directories"),
    ("cost", "jaxogn.analysis.cost", "complexity table (params and MACs) of every method"),
    ("render", "jaxogn.analysis.render", "replay an evaluated flight through MuJoCo's renderer"),
    ("bench", "benchmarks.__main__", "the benchmark suite (run from a repository checkout)"),
)


def _delegated_main(module: str):
    import importlib

    if module.startswith("benchmarks") and Path("benchmarks", "__main__.py").exists():
        sys.path.insert(0, str(Path.cwd()))  # the console script's path lacks the checkout
    try:
        return importlib.import_module(module).main
    except ModuleNotFoundError as e:
        if module.startswith("benchmarks"):
            raise UsageError(
                "jaxogn bench needs the repository's benchmarks/ folder: run it "
                "from a checkout of jaxogn (or python -m benchmarks)"
            ) from e
        raise


def main(argv: list[str] | None = None) -> int:
    from jaxogn.training.distributed import initialize_distributed

    initialize_distributed()  # multi-host when the standard variables are set
    argv = sys.argv[1:] if argv is None else list(argv)
    delegated = {name: module for name, module, _ in DELEGATED}
    if argv and argv[0] in delegated:
        try:
            return _delegated_main(delegated[argv[0]])(argv[1:])
        except UsageError as e:
            print(f"jaxogn {argv[0]}: error: {e}", file=sys.stderr)
            return EXIT_USAGE
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # argparse prints its one-line reason and exits 2
        return int(e.code or 0)
    from jaxogn.experiment.rundir import RunDirError

    try:
        return args.func(args)
    except (ConfigError, UsageError, RunDirError, FileNotFoundError) as e:
        print(f"jaxogn {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
