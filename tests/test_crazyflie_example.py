"""examples/fly_crazyflie.py: the dry run flies the simulator through the same loop as
a real flight, and the scripted expert reaches the target in it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from jaxogn import env
from jaxogn.config import make_config
from jaxogn.export import export_agent
from jaxogn.export_numpy_loader import load_policy
from jaxogn.sim.dynamics import quat_to_euler
from jaxogn.task.params import PAPER_REAL_WORLD_TARGETS
from jaxogn.training.trainer import make_train

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fly():
    spec = importlib.util.spec_from_file_location(
        "fly_crazyflie", ROOT / "examples" / "fly_crazyflie.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["fly_crazyflie"] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def policy_npz(tmp_path_factory):
    """An exported (initialised, untrained) TD3 smoke policy."""
    trainer = make_train(make_config("td3", "none", "smoke"))
    state = trainer.agent.init(jax.random.PRNGKey(0))
    path = tmp_path_factory.mktemp("policy") / "policy.npz"
    export_agent(trainer.agent, state, trainer.env, "npz", path)
    return path


@pytest.mark.parametrize("target", PAPER_REAL_WORLD_TARGETS)
def test_dry_run_expert_reaches_the_target(fly, target):
    controller = fly.load_controller("expert", target)
    link = fly.SimulatedLink(controller.task, 0.032)
    ok, seconds = fly.fly(link, controller, hold=6, max_time=30.0)
    assert ok and 0 < seconds < 30.0
    pos, t = np.asarray(link.sim.body.pos), np.asarray(target)
    task = controller.task
    assert task.d_risk <= np.linalg.norm(pos - t) < task.goal_outer  # in the goal ring
    yaw = float(quat_to_euler(link.sim.body.quat)[2])
    bearing = np.arctan2(t[1] - pos[1], t[0] - pos[0])
    assert abs(np.angle(np.exp(1j * (bearing - yaw)))) < np.deg2rad(30)  # facing it


def test_dry_run_command_line(fly, capsys):
    assert fly.main(["expert", "--target", "0.6", "0.0", "1.0", "--dry-run"]) == 0
    assert capsys.readouterr().out.startswith("simulated: reached the target (0.6, 0.0, 1.0)")


def test_exported_policy_commands_from_the_estimate_as_in_the_env(fly, policy_npz, capsys):
    controller = fly.load_controller(str(policy_npz), (0.6, 0.0, 1.0))
    link = fly.SimulatedLink(controller.task, 0.032)
    params = env.EnvParams(task=controller.task)
    obs, _ = env.reset_to_target(None, 0, params)  # the env's own first observation
    expected = np.clip(load_policy(policy_npz)(np.asarray(obs)), -1, 1) * np.asarray(
        controller.task.action_scale
    )
    np.testing.assert_allclose(controller.command(link.estimate()), expected, atol=1e-5)
    argv = [str(policy_npz), "--target", "0.6", "0.0", "1.0", "--dry-run", "--max-time", "1"]
    assert fly.main(argv) == 1  # untrained: it flies, but does not reach the target
    assert "did not reach the target" in capsys.readouterr().out


def test_bad_input_is_one_line_exit_2(fly, monkeypatch, capsys, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        fly.importlib.util, "find_spec", lambda n: None if n == "cflib" else real(n)
    )
    assert fly.main(["expert", "--target", "0.6", "0", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "fly_crazyflie: error: a real flight needs cflib: pip install 'jaxogn[crazyflie]'"
    (tmp_path / "x.npz").write_text("not a policy")
    assert fly.main([str(tmp_path / "x.npz"), "--target", "0", "0", "1", "--dry-run"]) == 2
    assert "not a policy exported with --format npz" in capsys.readouterr().err
