"""The Python API: ``jaxogn.train`` (its summaries equal what the CLI writes and prints
for the same config), ``jaxogn.Policy`` (JAX and NumPy, equal to the exported policy),
and the key-first argument order of the env functions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import tiny_toml

import jaxogn
from jaxogn import env
from jaxogn.api import resolve_config
from jaxogn.envs.expert import expert_action
from jaxogn.task.params import make_task

ROOT = Path(__file__).resolve().parent.parent

TINY_TOML = tiny_toml((1, 2))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same tiny config trained by the CLI (a subprocess) and by ``jaxogn.train``."""
    root = tmp_path_factory.mktemp("api")
    (root / "tiny.toml").write_text(TINY_TOML)
    cli = subprocess.run(
        [sys.executable, "-m", "jaxogn.cli.main", "train", "--config", "tiny.toml"]
        + ["--out", "cli", "--no-progress"],
        cwd=root,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert cli.returncode == 0, cli.stderr[-3000:]
    result = jaxogn.train(root / "tiny.toml", out=root / "api")
    return root, cli.stdout, result


def test_train_returns_the_summaries_the_cli_writes(runs):
    root, _, result = runs
    assert result.run_dir == root / "api" and (result.run_dir / "config.json").exists()
    assert result.config.total_steps == 200 and result.config.num_seeds == 2
    lines = [json.loads(x) for x in (root / "cli" / "metrics.jsonl").read_text().splitlines()]
    cli_evals = [r for r in lines if r["kind"] == "eval"]
    assert [e.step for e in result.evaluations] == [r["step"] for r in cli_evals] == [100, 200]
    for summary, record in zip(result.evaluations, cli_evals, strict=True):
        assert {"sr", "spl", "dts", "return"} <= set(summary.per_seed)
        for metric, values in summary.per_seed.items():
            np.testing.assert_allclose(values, record[metric], rtol=1e-6, atol=1e-7)
            assert summary.mean[metric] == pytest.approx(np.mean(record[metric]))
    assert result.final is result.evaluations[-1]


def test_train_final_summary_is_the_line_the_cli_prints(runs):
    _, stdout, result = runs
    final = result.final.per_seed
    line = "TD3 @ step 200: " + ", ".join(
        f"{label} {np.mean(final[key]):.3f} +/- {np.std(final[key]):.3f}"
        for key, label in (("sr", "SR"), ("spl", "SPL"), ("dts", "DTS"), ("return", "return"))
    )
    assert line in stdout


def test_resolve_config_takes_shorthands_and_set_fields():
    config = resolve_config(
        algo="sac",
        repr="none",
        preset="smoke",
        agent={"gamma": 0.9},
        num_seeds=3,
        set_fields=["repr.coef=0.5"],
    )
    assert (config.agent.algo, config.repr.kind, config.preset) == ("sac", "none", "smoke")
    assert config.agent.gamma == 0.9 and config.num_seeds == 3 and config.repr.coef == 0.5
    assert config.agent.lr == 3e-4  # SB3's SAC default under the smoke preset


def test_policy_acts_in_jax_and_numpy_like_the_export(runs, tmp_path):
    from jaxogn.export import export_policy
    from jaxogn.export_numpy_loader import load_policy

    _, _, result = runs
    policy = jaxogn.Policy.load(result.run_dir, seed=1)
    assert (policy.seed, policy.chunk, policy.method) == (1, 2, "TD3")
    obs = np.random.default_rng(0).uniform(-1, 1, (64, policy.env.obs_dim)).astype(np.float32)
    from_numpy = policy.act(obs)
    from_jax = policy.act(jnp.asarray(obs))
    assert isinstance(from_numpy, np.ndarray) and isinstance(from_jax, jax.Array)
    assert from_numpy.shape == (64, 4)
    np.testing.assert_allclose(from_numpy, np.asarray(from_jax), atol=1e-5)
    np.testing.assert_allclose(np.asarray(jax.jit(policy.act)(obs[0])), from_numpy[0], atol=1e-5)
    export_policy(result.run_dir, "npz", tmp_path / "policy.npz", seed=1)
    np.testing.assert_allclose(load_policy(tmp_path / "policy.npz")(obs), from_numpy, atol=1e-6)
    other = jaxogn.Policy.load(result.run_dir, seed=0).act(obs)
    assert not np.allclose(other, from_numpy)
    with pytest.raises(ValueError, match="seed 2 is out of range"):
        jaxogn.Policy.load(result.run_dir, seed=2)


def test_env_functions_take_the_key_first_and_the_former_order():
    params = env.make(task=make_task({"wind": {}}))  # a variant: the reset draws from the key
    key = jax.random.PRNGKey(3)
    obs, state = env.reset_to_target(key, 5, params)
    old_obs, old_state = env.reset_to_target(params, 5, key)
    np.testing.assert_array_equal(obs, old_obs)
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(jnp.all(a == b)), state, old_state))
    np.testing.assert_array_equal(state.target, params.task.targets[5])
    action = expert_action(None, state, params)
    np.testing.assert_array_equal(action, expert_action(params, state))
    np.testing.assert_array_equal(jax.jit(expert_action)(key, state, params), action)
