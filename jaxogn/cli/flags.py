"""Flags and value types shared by the subcommands (one definition each)."""

from __future__ import annotations

import argparse

from jaxogn.config import (
    BACKENDS,
    CHECKPOINT_MINUTES,
    PRESET_HELP,
    PRESETS,
    TASK_HELP,
    TASK_PRESETS,
    ConfigError,
)
from jaxogn.methods import OBSERVATIONS, algorithms, representations
from jaxogn.protocol import AUTHORS

EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT, as shells report it).
EXIT_INTERRUPTED = 130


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
#: What each of ``RUN_FLAGS`` and ``AGENT_FLAGS`` sets (the default is added from the presets).
FLAG_HELP = {
    "seeds": "seeds trained in parallel",
    "seed": "base seed: seed i of a run uses split(PRNGKey(seed), seeds)[i]",
    "steps": "env transitions per seed",
    "num_envs": "parallel envs per seed",
    "chunk_steps": "transitions per seed between logs, evaluations and checkpoints",
    "learning_starts": "random-action transitions per seed before the first update",
    "buffer_size": "replay buffer capacity per seed, transitions",
    "eval_trials": "evaluation episodes per target and seed",
    "batch_size": "replay batch per update",
    "lr": "Adam learning rate of actor and critic",
}


def _text(value) -> str:
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def preset_default(get) -> str:
    """'default N', or 'default: paper N, fast M, ...' (per algorithm where they differ)
    of the value ``get(config)`` of the presets' configs."""
    from jaxogn.config import make_config

    per_preset = {}
    for preset in PRESETS:
        by_value: dict[str, list[str]] = {}
        for algo in algorithms():
            by_value.setdefault(_text(get(make_config(algo, "none", preset))), []).append(algo)
        if len(by_value) == 1:
            per_preset[preset] = next(iter(by_value))
        else:
            per_preset[preset] = ", ".join(f"{'/'.join(a)} {v}" for v, a in by_value.items())
    if len(set(per_preset.values())) == 1:
        return f"default {next(iter(per_preset.values()))}"
    return "default: " + "; ".join(f"{p} {v}" for p, v in per_preset.items())


def preset_help() -> str:
    """The ``--preset`` help: what each preset is."""
    return "run preset (default paper): " + "; ".join(f"{p}: {h}" for p, h in PRESET_HELP.items())


def add_run_flags(p: argparse.ArgumentParser, flags: dict = RUN_FLAGS) -> None:
    """``flags`` (``RUN_FLAGS``, ``AGENT_FLAGS``) as options, each help with its default."""
    sections = {"agent": ("batch_size", "lr")}
    for flag, (field, kind) in flags.items():
        if flag in sections["agent"]:
            get = lambda c, f=field: getattr(c.agent, f)
        else:
            get = lambda c, f=field: getattr(c, f)
        p.add_argument(
            "--" + flag.replace("_", "-"),
            type=kind,
            default=None,
            help=f"{FLAG_HELP[flag]} ({preset_default(get)})",
        )


def eval_chunks_help() -> str:
    return (
        "comma-separated chunks after which to evaluate "
        f"({preset_default(lambda c: c.eval_chunks)})"
    )


def add_protocol_flag(p: argparse.ArgumentParser) -> None:
    """``--protocol paper|authors|authors:FIELD,...`` (``jaxogn.protocol``)."""
    fields = "; ".join(f"{f.name}: {f.summary}" for f in AUTHORS)
    p.add_argument(
        "--protocol",
        default="paper",
        metavar="paper|authors|authors:FIELD,...",
        help="the paper's text (default paper), the authors' code (authors: every field), "
        f"or the paper's protocol with some of the authors' fields ({fields}); "
        "docs/protocols.md cites each in their code",
    )


def add_task_flag(p: argparse.ArgumentParser, default: str | None = "paper") -> None:
    """``--task NAME``: the task preset (``jaxogn.config.TASK_PRESETS``)."""
    what = "; ".join(f"{name}: {text}" for name, text in TASK_HELP.items())
    shown = default or "the run's task"
    p.add_argument(
        "--task",
        choices=tuple(TASK_PRESETS),
        default=default,
        help=f"task variant (default {shown}): {what}",
    )


def add_config_flags(p: argparse.ArgumentParser, *, single: bool = True) -> None:
    """Flags that select and override a configuration."""
    if single:
        p.add_argument(
            "--algo", choices=algorithms(), default="td3", help="RL algorithm (default %(default)s)"
        )
        p.add_argument(
            "--repr",
            choices=representations(),
            default="amelpred-sto",
            help="state representation (default %(default)s)",
        )
        p.add_argument(
            "--env",
            default="ogn",
            metavar="ogn|gymnax:ID|brax:NAME",
            help="environment: the paper's OGN task, or a gymnax or Brax env evaluated by "
            "its episodic return, e.g. gymnax:Pendulum-v1, brax:inverted_pendulum "
            "(default %(default)s)",
        )
        p.add_argument(
            "--obs",
            choices=OBSERVATIONS,
            default=None,
            help="OGN observation: target sensors (ts) or target coordinates (tc) (default ts)",
        )
    p.add_argument("--preset", choices=PRESETS, default="paper", help=preset_help())
    add_protocol_flag(p)
    add_task_flag(p)
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="OGN physics backend (default analytic)",
    )
    add_run_flags(p, {**RUN_FLAGS, **AGENT_FLAGS})
    p.add_argument("--eval-chunks", default=None, help=eval_chunks_help())
    p.add_argument(
        "--checkpoint-every",
        type=positive_int,
        default=1,
        help="chunks between checkpoints (default 1: Ctrl-C loses at most the chunk "
        "in progress; the last chunk always saves)",
    )
    p.add_argument(
        "--checkpoint-minutes",
        type=positive_float,
        default=CHECKPOINT_MINUTES,
        help="minutes of training after which a checkpoint is due as well, inside a "
        "chunk too (default %(default)g: Ctrl-C loses at most that much work)",
    )
    add_devices_flag(p)
    add_cache_flag(p)
    p.add_argument(
        "--resume", action="store_true", help="continue an existing run from its last checkpoint"
    )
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


#: Flags of the OGN env alone (rejected with another ``--env``).
OGN_FLAGS = ("obs", "backend")


def config_from_args(args, algo: str, repr_kind: str, observation: str | None):
    """Resolve a ``TrainConfig`` from parsed flags (raises ConfigError, also for an OGN
    flag given with another ``--env``)."""
    from jaxogn.config import make_config, task_preset

    env = getattr(args, "env", "ogn")
    given = [f"--{f}" for f in OGN_FLAGS if getattr(args, f, None) is not None]
    if getattr(args, "task", "paper") != "paper":
        given.append("--task")
    if env != "ogn" and given:
        raise ConfigError(f"{' and '.join(given)}: options of the OGN env, not of {env}")
    run = run_overrides(args)
    run["task"] = task_preset(args.task)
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
        protocol=getattr(args, "protocol", "paper"),
        agent=agent,
        env=env,
        observation=observation or "ts",
        backend=args.backend or "analytic",
        **run,
    )


def add_cache_flag(p: argparse.ArgumentParser) -> None:
    """``--no-compile-cache`` (read by ``jaxogn.cli.compile_cache`` before parsing)."""
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="compile afresh and keep nothing (default: compiled programs are cached in "
        "~/.cache/jaxogn/jax, or JAXOGN_CACHE_DIR; JAXOGN_CACHE_DIR=off turns it off)",
    )


def add_devices_flag(p: argparse.ArgumentParser) -> None:
    """``--devices N``: shard the runs over the first N devices."""
    p.add_argument(
        "--devices",
        type=positive_int,
        default=None,
        help="devices to shard the seeds over (default: all visible)",
    )
