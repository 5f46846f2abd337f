"""The two experimental protocols: the paper's text, and the authors' code.

The spec follows the paper's text; every field of the configs defaults to it (the
``paper`` protocol). The authors' public code (sb3-srl, their experiment scripts in
autonomous-uav, gym-webots-drone) differs in a few places. Each difference is one
``ProtocolField`` of ``AUTHORS``: the config fields it sets, the authors' values, what
it changes and where their code does it (``docs/protocols.md`` has the table with
file and line, and the differences left out).

    --protocol paper                        # the paper's text (default)
    --protocol authors                      # every field of AUTHORS
    --protocol authors:success_truncates    # the paper's protocol with these fields

Imports nothing of jaxogn, so the config can resolve a protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

PROTOCOLS = ("paper", "authors")
#: Agent steps an evaluation episode runs in the authors' scripts (``--eval-steps``).
AUTHORS_EVAL_STEPS = 60


@dataclass(frozen=True)
class ProtocolField:
    """One difference between the paper's text and the authors' code.

    Attributes:
        name: the field's name in ``--protocol authors:NAME``.
        changes: (section, config field, the authors' value) triples; section is
            'task' (a ``TaskParams`` override), 'agent', 'repr' or 'run' (``TrainConfig``).
        summary: what it changes, one line.
        algos, repr_kinds: the algorithms and representations it applies to (None:
            every run); elsewhere the authors' code does as the paper says.
    """

    name: str
    changes: tuple[tuple[str, str, Any], ...]
    summary: str
    algos: tuple[str, ...] | None = None
    repr_kinds: tuple[str, ...] | None = None

    def applies(self, algo: str, repr_kind: str) -> bool:
        return (self.algos is None or algo in self.algos) and (
            self.repr_kinds is None or repr_kind in self.repr_kinds
        )


AUTHORS = (
    ProtocolField(
        "success_truncates",
        (("task", "success_truncates", True),),
        "a success ends the episode as truncated: the TD target bootstraps through the goal",
    ),
    ProtocolField(
        "reward",
        (("task", "authors_reward", True),),
        "their env's shaping: r_vel clipped and weighted by the pose, penalties replace it",
    ),
    ProtocolField(
        "success_test",
        (("task", "authors_success", True),),
        "their success test: orientation factor (1 + cos e) / 2, not 1 - |e| / pi",
    ),
    ProtocolField(
        "still_counter",
        (("task", "still_consecutive", True),),
        "the 5 s no-movement limit counts consecutive time, not the episode's total",
    ),
    ProtocolField(
        "observation",
        (("task", "normalise_obs", False),),
        "observations in physical units, not scaled and clipped to [-1, 1]",
    ),
    ProtocolField(
        "eval_steps",
        (("run", "eval_max_steps", AUTHORS_EVAL_STEPS),),
        f"evaluation episodes capped at {AUTHORS_EVAL_STEPS} agent steps, the rest not reached",
    ),
    ProtocolField(
        "batch_size",
        (("agent", "batch_size", 128),),
        "replay batch 128 for every algorithm",
    ),
    ProtocolField(
        "init",
        (("agent", "authors_init", True),),
        "PyTorch's default init for actor and critic, orthogonal gain 1 for the SRL nets",
    ),
    ProtocolField(
        "target_cadence",
        (("repr", "target_delayed", True),),
        "TD3's target encoder moves with the actor step (every policy_delay updates)",
        algos=("td3",),
        repr_kinds=("amelpred-det", "amelpred-sto", "spr"),
    ),
    ProtocolField(
        "separate_samples",
        (("repr", "separate_samples", True),),
        "AmelPredSto's critic and KL draw their own samples of the encoder",
        repr_kinds=("amelpred-sto",),
    ),
)
AUTHORS_BY_NAME = {f.name: f for f in AUTHORS}


def parse(text: str) -> tuple[str, ...]:
    """The ``AUTHORS`` field names of a protocol: 'paper' -> (), 'authors' -> all,
    'authors:a,b' -> ('a', 'b'). ``ValueError`` (one line) for anything else."""
    kind, sep, names = str(text).partition(":")
    if kind not in PROTOCOLS or (sep and kind != "authors"):
        raise ValueError(
            f"unknown protocol {text!r}; use 'paper', 'authors' or 'authors:FIELD,...' "
            f"with FIELD one of {', '.join(AUTHORS_BY_NAME)}"
        )
    if kind == "paper":
        return ()
    if not sep:
        return tuple(AUTHORS_BY_NAME)
    chosen = tuple(n for n in names.split(",") if n)
    unknown = [n for n in chosen if n not in AUTHORS_BY_NAME]
    if unknown or not chosen or len(set(chosen)) != len(chosen):
        raise ValueError(
            f"protocol {text!r}: fields must be distinct names from {', '.join(AUTHORS_BY_NAME)}"
        )
    return chosen


def overrides(text: str, algo: str, repr_kind: str) -> dict[str, dict[str, Any]]:
    """The config overrides of protocol ``text`` for a run of ``algo`` and
    ``repr_kind``: section ('task', 'agent', 'repr', 'run') -> {field: value}."""
    out: dict[str, dict[str, Any]] = {"task": {}, "agent": {}, "repr": {}, "run": {}}
    for name in parse(text):
        field = AUTHORS_BY_NAME[name]
        if field.applies(algo, repr_kind):
            for section, key, value in field.changes:
                out[section][key] = value
    return out
