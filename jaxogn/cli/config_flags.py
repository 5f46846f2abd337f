"""``jaxogn train --config FILE --set section.field=value --print-config``.

The layers, later winning: the preset's defaults, the file, the flags given on the
command line (``--seeds``, ``--lr``, ``--task`` ...), then each ``--set``. Without a
file or ``--set`` the flags resolve as ever (``flags.config_from_args``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

from jaxogn import config_files
from jaxogn.cli.flags import AGENT_FLAGS, RUN_FLAGS, config_from_args, parse_eval_chunks
from jaxogn.config import TrainConfig, task_preset

_same = lambda value: value
#: Flags that set one config field: flag dest -> (section or None, field, value -> field
#: value). Any other flag whose dest names a ``TrainConfig`` field sets it as given.
FIELD_FLAGS = {
    **{flag: (None, field, _same) for flag, (field, _) in RUN_FLAGS.items()},
    **{flag: ("agent", field, _same) for flag, (field, _) in AGENT_FLAGS.items()},
    "algo": ("agent", "algo", _same),
    "repr": ("repr", "kind", _same),
    "obs": (None, "observation", _same),
    "task": (None, "task", task_preset),
    "eval_chunks": (None, "eval_chunks", parse_eval_chunks),
}


def add_config_file_flags(p: argparse.ArgumentParser) -> None:
    """``--config``, ``--set`` (repeatable) and ``--print-config``."""
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="config file (.toml, .yaml or a run's config.json) over the preset; "
        "flags and --set override it (default: none)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="set_fields",
        metavar="SECTION.FIELD=VALUE",
        help="set any config field, e.g. agent.gamma=0.98, repr.coef=0.5, "
        "agent.hidden=[256,256], num_seeds=3, task.episode_time=5 (values as JSON or "
        "TOML literals; repeatable; applied last; default: none)",
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the resolved config as JSON and exit without training",
    )


def given_flags(parser: argparse.ArgumentParser, argv: list[str]) -> set[str]:
    """The dests of the options that ``argv`` gives (abbreviated or not), as parsed by
    ``parser`` (the subcommand's)."""
    unset = object()
    appending = (argparse._AppendAction, argparse._ExtendAction)
    start = {a.dest: None if isinstance(a, appending) else unset for a in parser._actions}
    parsed = vars(parser.parse_args(argv, namespace=argparse.Namespace(**start)))
    return {k for k, v in parsed.items() if v is not start.get(k, unset)}


def flag_layer(args, given: set[str]) -> dict:
    """The override layer of the flags in ``given``."""
    layer: dict = {}
    top = {f.name for f in dataclasses.fields(TrainConfig)}
    for dest in sorted(given):
        section, field, convert = FIELD_FLAGS.get(dest, (None, dest, _same))
        if section is None and field not in top:
            continue
        value = convert(getattr(args, dest))
        (layer if section is None else layer.setdefault(section, {}))[field] = value
    return layer


def train_config(args, parser: argparse.ArgumentParser) -> TrainConfig:
    """The ``TrainConfig`` of ``jaxogn train``'s parsed ``args`` (``args.argv`` after
    the subcommand name, parsed by ``parser``)."""
    if args.config is None and not args.set_fields:
        return config_from_args(args, args.algo, args.repr, args.obs)
    layers = [config_files.load_file(args.config)] if args.config else []
    layers.append(flag_layer(args, given_flags(parser, args.argv[1:])))
    layers.append(config_files.parse_set(args.set_fields))
    return config_files.resolve(layers)


def config_json(config: TrainConfig) -> str:
    """The resolved config as ``--print-config`` shows it (a valid ``--config`` file)."""
    return json.dumps(config.to_dict(), indent=2)
