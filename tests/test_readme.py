"""Every ```python block of README.md runs as written, alone, in a fresh interpreter.

The robot-side block loads ``policy.npz`` with ``export_numpy_loader``: it runs in a
folder holding both, as on the robot after ``jaxogn export``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import jax
import pytest

from jaxogn.config import make_config
from jaxogn.export import export_agent
from jaxogn.training.trainer import make_train

ROOT = Path(__file__).resolve().parent.parent
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def _robot_folder(folder: Path) -> None:
    """policy.npz (an initialised smoke agent) and the loader, as on the robot."""
    trainer = make_train(make_config("td3", "amelpred-sto", "smoke"))
    state = trainer.agent.init(jax.random.PRNGKey(0))
    export_agent(trainer.agent, state, trainer.env, "npz", folder / "policy.npz")
    shutil.copy(ROOT / "jaxogn" / "export_numpy_loader.py", folder)


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_block_runs(index, tmp_path):
    code = BLOCKS[index]
    if "export_numpy_loader" in code:
        _robot_folder(tmp_path)
        env = {**os.environ, "PYTHONPATH": str(tmp_path)}  # the robot has numpy only
    else:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert result.returncode == 0, result.stderr[-3000:]


def test_first_block_stops_at_the_end_of_the_episode():
    assert "break" in BLOCKS[0] and "jax.jit(env.step)" in BLOCKS[0]
