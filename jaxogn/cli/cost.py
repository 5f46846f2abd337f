"""``jaxogn cost``: the complexity table of the paper's methods."""

from __future__ import annotations

import argparse
import json

from jaxogn.analysis.cost import format_table, paper_table
from jaxogn.task.sensors import OBS_DIMS

DESCRIPTION = (
    "Print the paper's complexity table: parameters and multiply-accumulates of every "
    "method, for learning and for evaluation, counted from the initialised networks."
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxogn cost", description=DESCRIPTION)
    p.add_argument(
        "--obs",
        choices=tuple(OBS_DIMS)[1:],
        default="ts",
        help="observation the networks take (default %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of markdown")
    return p


def main(argv: list[str] | None = None) -> int:
    """``jaxogn cost [--obs ts|tc] [--json]``: print the table."""
    args = build_parser().parse_args(argv)
    rows = paper_table(args.obs)
    print(json.dumps(rows, indent=2) if args.json else format_table(rows))
    return 0
