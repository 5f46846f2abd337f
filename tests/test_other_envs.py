"""AmelPred on other environments: the env protocol, the gymnax and Brax adapters (a
hand-written Brax-shaped env; the real Brax when installed), the errors for envs that
do not fit, the command line, and learning on gymnax Pendulum-v1 against a uniform
random policy measured in the same test."""

from __future__ import annotations

import json
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from jaxogn.cli import main as cli
from jaxogn.config import ConfigError, make_config
from jaxogn.env import EnvParams
from jaxogn.envs import wrappers
from jaxogn.envs.brax_env import BraxEnv
from jaxogn.envs.ogn import OGNEnv
from jaxogn.envs.protocol import ActionSpec
from jaxogn.training.environments import make_env
from jaxogn.training.evaluate import episode_returns, random_policy
from jaxogn.training.trainer import make_train

gymnax = pytest.importorskip("gymnax")

PENDULUM = "gymnax:Pendulum-v1"


# ---- the protocol ----------------------------------------------------------------------
def test_action_spec_scales_the_agents_box_to_the_env_bounds():
    spec = ActionSpec("continuous", 2, (-2.0, 0.0), (2.0, 1.0))
    a = jnp.array([[-1.0, -1.0], [0.0, 0.0], [1.0, 1.0], [3.0, -5.0]])
    np.testing.assert_allclose(spec.scale(a), [[-2, 0], [0, 0.5], [2, 1], [2, 0]])
    assert ActionSpec("discrete", 9).scale(4) == 4
    with pytest.raises(ValueError, match="2 low and high bounds"):
        ActionSpec("continuous", 2, (-1.0,), (1.0,))


def test_ogn_env_is_its_auto_reset_wrapper():
    params = EnvParams()
    env = OGNEnv.for_params(params)
    assert (env.obs_dim, env.action.dim, env.action.discrete) == (18, 4, False)
    discrete = OGNEnv.for_params(EnvParams(action_type="discrete", observation="tc"))
    assert (discrete.action.kind, discrete.action.dim) == ("discrete", 9)
    key = jax.random.PRNGKey(3)
    _, state = env.reset(key, params)
    ours = env.step(key, state, jnp.full(4, 0.3), params)
    theirs = wrappers.step(key, state, jnp.full(4, 0.3), params)
    jax.tree.map(np.testing.assert_array_equal, ours, theirs)


# ---- gymnax ------------------------------------------------------------------------------
def test_gymnax_adapter_is_gymnax_step_with_scaled_actions_and_episode_return():
    env, params = make_env(make_config("td3", "none", "smoke", env=PENDULUM))[:2]
    raw, raw_params = gymnax.make("Pendulum-v1")
    assert (env.obs_dim, env.action, env.max_episode_steps) == (
        3,
        ActionSpec("continuous", 1, (-2.0,), (2.0,)),
        200,
    )
    step, raw_step = jax.jit(env.step), jax.jit(raw.step)
    key = jax.random.PRNGKey(0)
    obs, state = env.reset(key, params)
    total = 0.0
    for t in range(201):
        key, k_act, k_step = jax.random.split(key, 3)
        action = jax.random.uniform(k_act, (1,), minval=-1.0, maxval=1.0)
        want = raw_step(k_step, state.env, 2.0 * action, raw_params)
        obs, state, reward, term, trunc, info = step(k_step, state, action, params)
        np.testing.assert_allclose(obs, want[0], rtol=1e-6)
        np.testing.assert_allclose(reward, want[2], rtol=1e-6)
        assert (bool(term), bool(trunc)) == (bool(want[3]), bool(want[4]))
        np.testing.assert_allclose(
            info["final_observation"], want[5]["final_observation"], rtol=1e-6
        )
        total += float(reward)
        if t == 199:  # Pendulum truncates after 200 steps, and the return restarts
            assert bool(trunc) and not bool(term)
            np.testing.assert_allclose(info["episode_return"], total, rtol=1e-4)
            total = 0.0
    assert int(state.episode_length) == 1


def test_envs_that_do_not_fit_are_config_errors(monkeypatch):
    cases = {
        ("td3", "gymnax:NoSuchEnv-v0"): "unknown gymnax environment 'NoSuchEnv-v0'; registered:",
        ("dqn", PENDULUM): "gymnax:Pendulum-v1 has continuous actions; use td3 or sac",
        ("td3", "gymnax:CartPole-v1"): "has discrete actions; use dqn",
        ("td3", "gym:Pendulum-v1"): "unknown env 'gym:Pendulum-v1'",
        ("td3", "custom:mine"): "a custom env needs one",
    }
    for (algo, env), message in cases.items():
        with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
            make_env(make_config(algo, "none", "smoke", env=env))
    with pytest.raises(ConfigError, match="observation, task: options of the OGN env"):
        make_config("td3", "none", "smoke", env=PENDULUM, observation="tc", task={"d_goal": 0.4})
    monkeypatch.setitem(sys.modules, "gymnax", None)  # as if not installed
    with pytest.raises(ConfigError, match=r"pip install 'jaxogn\[gymnax\]'"):
        make_env(make_config("td3", "none", "smoke", env=PENDULUM))


# ---- Brax (the documented Env API) ------------------------------------------------------
@struct.dataclass
class PointState:
    """Brax's ``State`` fields the adapter reads (and a pipeline state)."""

    pipeline_state: jnp.ndarray
    obs: jnp.ndarray
    reward: jnp.ndarray
    done: jnp.ndarray


class PointMass:
    """A Brax-shaped env: a point on a line, x' = x + 0.1 a; reward -|x|; done (float,
    as Brax's) once |x| > 1. Starts at x ~ U(-0.5, 0.5)."""

    observation_size = 2
    action_size = 1
    backend = "test"

    def reset(self, rng) -> PointState:
        x = jax.random.uniform(rng, (), minval=-0.5, maxval=0.5)
        return PointState(x, jnp.stack([x, 1.0]), jnp.zeros(()), jnp.zeros(()))

    def step(self, state: PointState, action) -> PointState:
        x = state.pipeline_state + 0.1 * action[0]
        done = (jnp.abs(x) > 1.0).astype(jnp.float32)
        return PointState(x, jnp.stack([x, 1.0]), -jnp.abs(x), done)


def test_brax_adapter_terminates_truncates_and_resets():
    env = BraxEnv(PointMass(), "custom:point-mass", episode_length=5)
    assert (env.obs_dim, env.action, env.max_episode_steps) == (
        2,
        ActionSpec("continuous", 1, (-1.0,), (1.0,)),
        5,
    )
    step = jax.jit(env.step)
    obs, state = env.reset(jax.random.PRNGKey(0), None)
    x0 = float(obs[0])
    # Pushing right: x + 0.1 t crosses 1 (termination) only after 5 steps when x0 < 0.5.
    ends = []
    for t in range(5):
        obs, state, reward, term, trunc, info = step(
            jax.random.PRNGKey(t), state, jnp.ones(1), None
        )
        ends.append((bool(term), bool(trunc)))
    assert ends == [(False, False)] * 4 + [(False, True)]
    np.testing.assert_allclose(info["final_observation"][0], x0 + 0.5, rtol=1e-5)
    want = -sum(abs(x0 + 0.1 * (t + 1)) for t in range(5))
    np.testing.assert_allclose(info["episode_return"], want, rtol=1e-5)
    assert int(state.env.time) == 0 and int(state.episode_length) == 0
    # A long episode ends by termination: x leaves [-1, 1] within 15 steps of +1 pushes.
    env = BraxEnv(PointMass(), "custom:point-mass", episode_length=100)
    step = jax.jit(env.step)
    obs, state = env.reset(jax.random.PRNGKey(0), None)
    for t in range(15):
        obs, state, reward, term, trunc, info = step(
            jax.random.PRNGKey(t), state, jnp.ones(1), None
        )
        if bool(term):
            break
    assert bool(term) and not bool(trunc) and float(info["final_observation"][0]) > 1.0


def test_episode_returns_count_each_episode_until_it_first_ends():
    push = lambda obs, key: jnp.ones((obs.shape[0], 1))
    key = jax.random.PRNGKey(5)
    starts = jax.vmap(PointMass().reset)(jax.random.split(jax.random.split(key)[0], 4)).obs[:, 0]
    # Truncated after 5 steps (the horizon of 12 runs on into the next episodes).
    env = BraxEnv(PointMass(), "custom:point-mass", episode_length=5)
    out = episode_returns(env, None, push, key, 4, horizon=12)
    np.testing.assert_array_equal(out["length"], [5] * 4)
    want = -sum(np.abs(starts + 0.1 * t) for t in range(1, 6))
    np.testing.assert_allclose(out["return"], want, rtol=1e-5)
    # Terminated when x passes 1: after floor((1 - x0) / 0.1) + 1 steps.
    env = BraxEnv(PointMass(), "custom:point-mass", episode_length=100)
    out = episode_returns(env, None, push, key, 4, horizon=100)
    np.testing.assert_array_equal(out["length"], np.floor((1 - starts) / 0.1) + 1)


def test_a_custom_env_trains_and_evaluates_by_episodic_return():
    env = BraxEnv(PointMass(), "custom:point-mass", episode_length=20)
    cfg = make_config(
        "sac",
        "amelpred-sto",
        "smoke",
        env="custom:point-mass",
        num_seeds=2,
        total_steps=200,
        chunk_steps=100,
        learning_starts=100,
        eval_chunks=(2,),
        eval_trials=3,
    )
    trainer = make_train(cfg, env=(env, None))
    state, logs, evals = jax.jit(trainer.train)()
    assert set(logs) == {"losses", "episodes", "episode_return", "updates"}
    assert evals[0]["return"].shape == (2, 3) and evals[0]["length"].shape == (2, 3)
    assert np.all(evals[0]["length"] >= 1) and np.all(evals[0]["length"] <= 20)
    assert np.all(np.isfinite(logs["losses"]["critic_loss"]))
    summary = trainer.evaluation.summarise(evals[0], None)
    assert summary["return"].shape == (2,)


def test_dqn_trains_on_a_discrete_gymnax_env():
    cfg = make_config(
        "dqn",
        "amelpred-sto",
        "smoke",
        env="gymnax:CartPole-v1",
        total_steps=400,
        chunk_steps=200,
        learning_starts=100,
        eval_chunks=(2,),
        eval_trials=3,
    )
    trainer = make_train(cfg)
    assert trainer.environment.action == ActionSpec("discrete", 2)
    _, logs, evals = jax.jit(trainer.train)()
    assert np.all(logs["episodes"] > 0) and list(logs["updates"]) == [25, 50]
    # CartPole pays 1 per step: every evaluation episode returns its length.
    np.testing.assert_array_equal(evals[0]["return"], evals[0]["length"])


# ---- the command line --------------------------------------------------------------------
def test_cli_trains_a_gymnax_env_into_a_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--env", PENDULUM, "--algo", "td3", "--repr", "amelpred-sto"]
    argv += ["--preset", "smoke", "--steps", "400", "--chunk-steps", "200"]
    argv += ["--learning-starts", "100", "--eval-chunks", "2", "--eval-trials", "2"]
    assert cli.main([*argv, "--out", str(out), "--no-progress"]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["env"] == PENDULUM
    records = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    (evaluation,) = [r for r in records if r["kind"] == "eval"]
    assert set(evaluation) == {"kind", "chunk", "step", "return", "length"}
    assert len(evaluation["return"]) == 2 and evaluation["length"] == [200.0, 200.0]
    chunk = [r for r in records if r["kind"] == "chunk"][-1]
    assert "episode_return" in chunk and "episode_success" not in chunk
    assert "TD3-AmelPredSto @ step 400: return " in capsys.readouterr().out
    assert cli.main(["eval", str(out)]) == 0
    assert ", length 200.000 +/- 0.000" in capsys.readouterr().out
    assert cli.main(["export", str(out), "--format", "npz", "--out", str(tmp_path / "p")]) == 2
    assert "export writes OGN policies" in capsys.readouterr().err
    assert cli.main(["report", str(out), "--out", str(tmp_path / "report")]) == 2
    assert "the report compares OGN runs" in capsys.readouterr().err
    assert cli.default_run_dir(make_config("td3", "amelpred-sto", "smoke", env=PENDULUM)).name == (
        "gymnax-pendulum-v1-td3-amelpredsto-smoke"
    )


@pytest.mark.parametrize("flag", [["--obs", "tc"], ["--backend", "mjx"]])
def test_cli_rejects_ogn_options_for_other_envs(flag, capsys, tmp_path):
    argv = ["train", "--env", PENDULUM, *flag, "--preset", "smoke", "--out", str(tmp_path)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"jaxogn train: error: {flag[0]}: options of the OGN env, not of {PENDULUM}"


# ---- learning on Pendulum-v1 ----------------------------------------------------------------
#: Pendulum-v1 at smoke size: 6 000 steps per seed (30 episodes), SB3 zoo's gamma 0.98
#: for Pendulum, 64-wide nets and 64-transition batches (about 20-40 s on a 2-core CPU).
LEARN = dict(
    num_seeds=2,
    total_steps=6_000,
    chunk_steps=1_500,
    learning_starts=500,
    buffer_capacity=6_000,
    eval_chunks=(4,),
    eval_trials=10,
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "algo, rep", [("td3", "none"), ("td3", "amelpred-sto"), ("sac", "amelpred-sto")]
)
def test_learning_on_pendulum_beats_a_random_policy(algo, rep):
    agent = dict(hidden=(64, 64), batch_size=64, gamma=0.98)
    cfg = make_config(algo, rep, "smoke", env=PENDULUM, agent=agent, **LEARN)
    trainer = make_train(cfg)
    evals = jax.jit(trainer.train)()[2]
    trained = trainer.evaluation.summarise(evals[-1], trainer.env)["return"]
    env, key = trainer.environment, jax.random.PRNGKey(1)
    uniform = episode_returns(env, trainer.env, random_policy(env.action), key, 64, 200)
    random = float(np.mean(uniform["return"]))
    # A uniform random policy scores about -1 200; a swung-up pendulum -150 to -400.
    assert np.mean(trained) > random + 400, (trained, random)
