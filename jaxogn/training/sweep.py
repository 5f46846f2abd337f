"""Hyperparameter sweeps: values x seeds as one run axis of one compiled program.

    sweep = parse_sweep("lr=1e-4,3e-4,1e-3")      # {'lr': [0.0001, 0.0003, 0.001]}
    arms = parse_sweep("base | lr=1e-4 | lr=1e-4;tau=0.01")
    #   [{}, {'lr': 0.0001}, {'lr': 0.0001, 'tau': 0.01}]
    points = expand(config, sweep)                # ((label, config), ...) per value

The sweepable values (``SWEEPABLE``) are the per-run hyperparameters of
``jaxogn.config.hparam_table()``: they live in each run's ``AgentState.hparams``, so
configs that differ only in them share shapes and code. Several names form their
Cartesian product, in the order given; arms (points separated by ``|``, one value per
name, ``base`` the config as it is) list the points one by one instead. Run (point p,
seed i) uses the key of seed i of the separate run of point p's config, so each point
trains exactly as that run.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

from jaxogn.config import ConfigError, TrainConfig, boolean_hparams, hparam_table, validate


def sweepable() -> tuple[str, ...]:
    """The names a sweep may change: every per-run hyperparameter (``hparam_table``)."""
    return tuple(hparam_table())


def __getattr__(name: str):
    if name == "SWEEPABLE":
        return sweepable()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _usage() -> str:
    return f"expected NAME=V1,V2,... with NAME one of {', '.join(sweepable())}"


def _check_name(name: str) -> None:
    """``ConfigError`` unless ``name`` is sweepable."""
    if name not in sweepable():
        raise ConfigError(f"cannot sweep {name!r}; sweepable: {', '.join(sweepable())}")


#: The label of an arm that changes nothing.
BASE = "base"


def parse_sweep(text: str) -> dict[str, list[float]] | list[dict[str, float]]:
    """``'lr=1e-4,3e-4'`` -> ``{'lr': [0.0001, 0.0003]}``; several names separated by
    ``;`` or spaces (``'lr=1e-4,3e-4;tau=0.005,0.01'``). Arms, separated by ``|``, give
    a list of points of one value per name (``'base | lr=1e-4'`` -> ``[{}, {'lr':
    0.0001}]``). Raises ``ConfigError`` with a one-line reason (unknown name, not a
    number, repeated name, value or arm, non-finite). Ranges (e.g. lr > 0) are checked
    against the config by ``expand``."""
    if "|" in text:
        arms = [_parse_arm(part.strip()) for part in text.split("|")]
        check_sweep(arms)
        return arms
    groups = [g for g in text.replace(";", " ").split() if g]
    if not groups:
        raise ConfigError(f"empty sweep; {_usage()}")
    sweep: dict[str, list[float]] = {}
    for group in groups:
        name, sep, values = group.partition("=")
        if not sep:
            raise ConfigError(f"sweep {group!r}: {_usage()}")
        _check_name(name)
        if name in sweep:
            raise ConfigError(f"sweep names {name!r} twice")
        sweep[name] = [_number(name, v) for v in values.split(",")]
    check_sweep(sweep)
    return sweep


def _parse_arm(text: str) -> dict[str, float]:
    """One arm: 'base' (or nothing) -> {}; 'a=1;b=0' -> {'a': 1.0, 'b': 0.0}."""
    if text in ("", BASE):
        return {}
    arm = parse_sweep(text)
    several = [n for n, vs in arm.items() if len(vs) != 1]
    if several:
        raise ConfigError(f"arm {text!r}: one value per name in an arm, got several for {several}")
    return {n: vs[0] for n, vs in arm.items()}


def _number(name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"sweep {name}: {text!r} is not a number") from None


def check_sweep(sweep: dict | list) -> None:
    """Names, and finite, distinct values; for arms, distinct arms (``ConfigError``,
    one line)."""
    if isinstance(sweep, list) and sweep:
        for arm in sweep:
            if not isinstance(arm, dict):
                raise ConfigError(f"an arm is a dict of name -> value, got {arm!r}")
            if arm:
                check_sweep({n: [v] for n, v in arm.items()})
        labels = [label(arm) for arm in sweep]
        if len(set(labels)) != len(labels):
            raise ConfigError(f"the arms list one point twice: {' | '.join(labels)}")
        return
    if not isinstance(sweep, dict) or not sweep:
        raise ConfigError(f"empty sweep; {_usage()}")
    for name, values in sweep.items():
        _check_name(name)
        if not values:
            raise ConfigError(f"sweep {name} has no values")
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"sweep {name}: values must be finite numbers, got {v!r}")
        if len(set(values)) != len(values):
            raise ConfigError(f"sweep {name} lists a value twice: {list(values)}")
        if name in boolean_hparams() and not set(values) <= {0, 1}:
            raise ConfigError(f"sweep {name}: values must be 0 or 1, got {list(values)}")


def label(values: dict[str, float]) -> str:
    """Point name (also its run directory): ``'lr=0.0003'``, ``'lr=0.0003,tau=0.01'``;
    ``'base'`` for no change."""
    return ",".join(f"{name}={float(v)!r}" for name, v in values.items()) or BASE


def names(sweep: dict | list) -> list[str]:
    """The hyperparameters a sweep (product or arms) changes, in first-seen order."""
    arms = sweep if isinstance(sweep, list) else [sweep]
    return list(dict.fromkeys(n for arm in arms for n in arm))


def normalised(sweep: dict | list) -> dict | list:
    """The sweep as plain floats (as sweep.json records it)."""
    if isinstance(sweep, list):
        return [{n: float(v) for n, v in arm.items()} for arm in sweep]
    return {n: [float(v) for v in vs] for n, vs in sweep.items()}


def with_values(config: TrainConfig, values: dict[str, float]) -> TrainConfig:
    """``config`` with the sweepable fields ``values`` replaced (a task switch in
    ``config.task``)."""
    changes: dict[str, dict] = {"agent": {}, "repr": {}, "task": {}}
    table, switches = hparam_table(), boolean_hparams()
    for name, v in values.items():
        section, field = table[name]
        changes[section][field] = bool(v) if name in switches else float(v)
    return dataclasses.replace(
        config,
        agent=dataclasses.replace(config.agent, **changes["agent"]),
        repr=dataclasses.replace(config.repr, **changes["repr"]),
        task={**config.task, **changes["task"]},
    )


def expand(config: TrainConfig, sweep: dict | list | None) -> tuple[tuple[str, TrainConfig], ...]:
    """The points of ``sweep`` over ``config``: (label, config) each, the Cartesian
    product in the given order, or the arms in theirs; ``(('', config),)`` without a
    sweep. Every point's config is validated (``ConfigError``: ``'sweep lr=-0.1: lr
    must be > 0, got -0.1'``)."""
    if sweep is None:
        return (("", validate(config)),)
    check_sweep(sweep)
    swept, table = names(sweep), hparam_table()
    if config.repr.kind == "none" and (used := [n for n in swept if table[n][0] == "repr"]):
        raise ConfigError(f"sweeping {', '.join(used)} needs a representation (repr is 'none')")
    if config.env != "ogn" and (used := [n for n in swept if table[n][0] == "task"]):
        raise ConfigError(f"sweeping {', '.join(used)} needs the OGN env (env is {config.env!r})")
    if isinstance(sweep, list):
        combos = sweep
    else:
        combos = [dict(zip(sweep, c, strict=True)) for c in itertools.product(*sweep.values())]
    points = []
    for values in combos:
        name = label(values)
        try:
            points.append((name, validate(with_values(config, values))))
        except ConfigError as e:
            raise ConfigError(f"sweep {name}: {e}") from None
    return tuple(points)
