"""Flags and value types shared by the subcommands (one definition each)."""

from __future__ import annotations

import argparse

from jaxogn.config import BACKENDS, PRESETS, ConfigError
from jaxogn.methods import ALGOS, OBSERVATIONS, REPRS

EXIT_USAGE = 2


class UsageError(ValueError):
    """Bad command-line input (exit status 2)."""


def _number(text: str, kind: type, above_zero: bool):
    """``kind(text)``, > 0 (``above_zero``) or >= 0, else an argparse type error."""
    try:
        value = kind(text)
    except ValueError:
        what = "an integer" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if above_zero and not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    if not above_zero and value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def positive_int(text: str) -> int:
    """An integer > 0."""
    return _number(text, int, True)


def nonneg_int(text: str) -> int:
    """An integer >= 0."""
    return _number(text, int, False)


def positive_float(text: str) -> float:
    """A number > 0."""
    return _number(text, float, True)


#: Run fields settable from the command line: flag -> (TrainConfig field, type).
RUN_FLAGS = {
    "seeds": ("num_seeds", positive_int),
    "seed": ("seed", nonneg_int),
    "steps": ("total_steps", positive_int),
    "num_envs": ("num_envs", positive_int),
    "chunk_steps": ("chunk_steps", positive_int),
    "learning_starts": ("learning_starts", nonneg_int),
    "buffer_size": ("buffer_capacity", positive_int),
    "eval_trials": ("eval_trials", positive_int),
}
AGENT_FLAGS = {"batch_size": ("batch_size", positive_int), "lr": ("lr", positive_float)}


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
        "--checkpoint-every", type=positive_int, default=5, help="chunks between checkpoints"
    )
    p.add_argument(
        "--devices",
        type=positive_int,
        default=None,
        help="devices to shard the seeds over (default: all visible)",
    )
    p.add_argument("--resume", action="store_true", help="continue an existing run")
    p.add_argument("--force", action="store_true", help="overwrite an existing run")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def parse_eval_chunks(text: str | None) -> tuple[int, ...] | None:
    """``--eval-chunks 5,10,50`` -> (5, 10, 50); None when not given; ``ConfigError``
    on anything but integers."""
    if not text:
        return None
    try:
        return tuple(int(c) for c in text.split(",") if c)
    except ValueError:
        raise ConfigError(f"--eval-chunks must be integers, got {text!r}") from None


def run_overrides(args) -> dict:
    """The ``RUN_FLAGS`` given on the command line as ``TrainConfig`` fields."""
    return {
        field: getattr(args, flag)
        for flag, (field, _) in RUN_FLAGS.items()
        if getattr(args, flag) is not None
    }


def config_from_args(args, algo: str, repr_kind: str, observation: str):
    """Resolve a ``TrainConfig`` from parsed flags (raises ConfigError)."""
    from jaxogn.config import make_config

    run = run_overrides(args)
    agent = {
        field: getattr(args, flag)
        for flag, (field, _) in AGENT_FLAGS.items()
        if getattr(args, flag) is not None
    }
    eval_chunks = parse_eval_chunks(args.eval_chunks)
    if eval_chunks is not None:
        run["eval_chunks"] = eval_chunks
    return make_config(
        algo,
        repr_kind,
        args.preset,
        agent=agent,
        observation=observation,
        backend=args.backend,
        **run,
    )
