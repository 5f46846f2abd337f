"""Every ``jaxogn`` command of README.md's shell blocks is valid as written: its flags
parse, and a ``train`` command's configuration passes the checks that run before
anything compiles (the Brax example once failed them: 100 000 steps in 9 000-step
chunks). Running them is CI's job (``.ci/run``) and the smoke tests'."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from jaxogn.cli import cost, grid, render, report
from jaxogn.cli import main as cli
from jaxogn.cli.flags import config_from_args

ROOT = Path(__file__).resolve().parent.parent
SHELL = re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
COMMANDS = [
    shlex.split(line[line.index("jaxogn ") :].split(" && ")[0], comments=True)
    for block in SHELL
    for line in block.splitlines()
    if re.search(r"(^|\s)jaxogn \w", line)
]
PARSERS = {"cost": cost, "grid": grid, "report": report, "render": render}


def test_the_readme_has_commands():
    assert any(c[1] == "train" for c in COMMANDS) and any("brax:" in " ".join(c) for c in COMMANDS)


@pytest.mark.parametrize("argv", COMMANDS, ids=[" ".join(c[1:4]) for c in COMMANDS])
def test_readme_command_is_valid(argv):
    name, args = argv[1], argv[2:]
    if name in PARSERS:
        PARSERS[name].build_parser().parse_args(args)
        return
    parsed = cli.build_parser().parse_args([name, *args])
    if name == "train":
        config_from_args(parsed, parsed.algo, parsed.repr, parsed.obs)
