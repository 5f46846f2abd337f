"""Policy export: the NumPy loader and ONNX Runtime give the JAX policy's actions, the
exported policy flies the env to the same metrics, and ``jaxogn export`` end to end."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime as ort
import pytest

from jaxogn.cli import main as cli
from jaxogn.config import make_config
from jaxogn.envs import wrappers
from jaxogn.experiment import runner
from jaxogn.export import export_agent
from jaxogn.export_numpy_loader import load_policy
from jaxogn.training.evaluate import run_episodes
from jaxogn.training.trainer import make_train

TOL = 1e-5
METHODS = [
    ("td3", "amelpred-sto"),
    ("sac", "amelpred-det"),
    ("td3", "none"),
    ("dqn", "amelpred-det"),
]


def jax_actions(agent, state, obs):
    act = jax.jit(lambda s, o: agent.act(s, o, jax.random.PRNGKey(0), 1.0, False))
    return np.asarray(act(state, obs))


def onnx_actions(path, obs):
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {"obs": obs})[0]


@pytest.fixture(scope="module")
def recorded_obs():
    """1 000 observations (50 envs x 20 agent steps of random actions), (1000, 18)."""
    params = make_train(make_config("td3", "none", "smoke")).env
    keys = jax.random.split(jax.random.PRNGKey(3), 50)
    obs, states = jax.vmap(wrappers.reset, in_axes=(0, None))(keys, params)
    step = jax.vmap(wrappers.step, in_axes=(0, 0, 0, None))

    def body(carry, key):
        obs, states = carry
        k_act, k_env = jax.random.split(key)
        actions = jax.random.uniform(k_act, (50, 4), minval=-1.0, maxval=1.0)
        next_obs, states, *_ = step(jax.random.split(k_env, 50), states, actions, params)
        return (next_obs, states), obs

    _, trace = jax.jit(lambda c, k: jax.lax.scan(body, c, k))(
        (obs, states), jax.random.split(jax.random.PRNGKey(4), 20)
    )
    return np.asarray(trace, np.float32).reshape(1000, params.obs_dim)


def random_state(agent, seed=0):
    """``agent.init``'s state with every parameter perturbed (non-zero biases, LayerNorm
    scales off 1), so that every exported array matters."""
    state = agent.init(jax.random.PRNGKey(seed))
    leaves, tree = jax.tree.flatten(state.params)
    rng = np.random.default_rng(seed)
    noisy = [
        np.asarray(x) + 0.1 * rng.standard_normal(np.shape(x)).astype(np.float32) for x in leaves
    ]
    return state.replace(params=jax.tree.unflatten(tree, noisy))


@pytest.mark.parametrize("algo,rep", METHODS, ids=[f"{a}-{r}" for a, r in METHODS])
def test_exported_policies_match_jax(algo, rep, recorded_obs, tmp_path):
    trainer = make_train(make_config(algo, rep, "smoke"))
    agent, env = trainer.agent, trainer.env
    state = random_state(agent)
    expected = jax_actions(agent, state, recorded_obs)
    npz = export_agent(agent, state, env, "npz", tmp_path / "p.npz", trainer.config.method)
    onx = export_agent(agent, state, env, "onnx", tmp_path / "p.onnx", trainer.config.method)
    policy = load_policy(npz)
    got = {"numpy": policy(recorded_obs), "onnx": onnx_actions(onx, recorded_obs)}
    for name, actions in got.items():
        assert actions.shape == expected.shape, name
        if algo == "dqn":
            mismatches = int(np.sum(actions != expected))
            assert mismatches == 0, f"{name}: {mismatches} of 1000 argmax actions differ"
        else:
            err = float(np.max(np.abs(actions - expected)))
            assert err <= TOL, f"{name}: max abs difference {err:.3g} > {TOL:g}"
    # one observation (obs_dim,) -> one action
    np.testing.assert_allclose(policy(recorded_obs[0]), got["numpy"][0], rtol=0, atol=TOL)
    # the metadata travels in both files
    meta = policy.meta
    props = {p.key: p.value for p in onnx.load(str(onx)).metadata_props}
    assert json.loads(props["jaxogn"]) == meta
    assert meta["method"] == trainer.config.method and meta["algo"] == algo
    assert meta["observation"]["dim"] == len(meta["observation"]["components"]) == 18
    np.testing.assert_allclose(meta["action"]["scale"], env.task.action_scale)
    assert meta["action"]["yaw_rate_deg_s"] == pytest.approx(72.0)
    assert ("table" in meta["action"]) == (algo == "dqn")


# ---- a tiny trained run: flight and the command line --------------------------------------


@pytest.fixture(scope="module")
def tiny_run(tiny_run_dir):
    return tiny_run_dir("td3", "amelpred-sto")[0]


def test_exported_policy_flies_like_the_jax_policy(tiny_run, tmp_path):
    seed = 1
    trainer, state, _ = runner.restore(tiny_run, devices=1)
    agent_state = jax.tree.map(lambda x: x[seed], state.seeds.agent)
    assert cli.main(["export", str(tiny_run), "--format", "npz", "--out", str(tmp_path / "p.npz"),
                     "--seed", str(seed)]) == 0  # fmt: skip
    loaded = load_policy(tmp_path / "p.npz")
    env, agent = trainer.env, trainer.agent

    def exported(obs):
        shape = jax.ShapeDtypeStruct((obs.shape[0], 4), jnp.float32)
        return jax.pure_callback(lambda o: np.asarray(loaded(o), np.float32), shape, obs)

    def native(obs):
        return agent.act(agent_state, obs, jax.random.PRNGKey(0), 1.0, False)

    key = jax.random.PRNGKey(7)
    fly = lambda policy: jax.device_get(jax.jit(lambda k: run_episodes(env, policy, k, 2))(key))
    a, b = fly(native), fly(exported)
    np.testing.assert_array_equal(a["success"], b["success"])
    np.testing.assert_array_equal(a["length"], b["length"])
    err = float(np.max(np.abs(a["return"] - b["return"])))
    assert err <= 1e-4, f"episode returns differ by {err:.3g}"


def test_export_command_writes_onnx_of_a_checkpoint(tiny_run, tmp_path, capsys):
    out = tmp_path / "policy.onnx"
    argv = ["export", str(tiny_run / "checkpoints" / "2"), "--format", "onnx", "--out", str(out)]
    assert cli.main(argv) == 0
    assert "wrote" in capsys.readouterr().out
    trainer, state, _ = runner.restore(tiny_run, 2, devices=1)
    agent_state = jax.tree.map(lambda x: x[0], state.seeds.agent)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, trainer.env.obs_dim)).astype(np.float32)
    err = np.max(np.abs(onnx_actions(out, obs) - jax_actions(trainer.agent, agent_state, obs)))
    assert err <= TOL, f"onnx: max abs difference {err:.3g}"
    props = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert props["method"] == "TD3-AmelPredSto" and props["observation"] == "ts"
    # an existing --out needs --force
    assert cli.main(argv) == 2
    assert "--force" in capsys.readouterr().err.strip().splitlines()[-1]
    assert cli.main([*argv, "--force"]) == 0


@pytest.mark.parametrize(
    "args,reason",
    [
        (["{run}/missing", "--format", "npz"], "not a run directory"),
        (["{run}/checkpoints/99", "--format", "npz"], "no such checkpoint"),
        (["{run}", "--format", "tflite"], "invalid choice"),
        (["{run}", "--format", "npz", "--seed", "2"], "out of range"),
        (["{run}", "--format", "npz", "--seed", "-1"], "must be >= 0"),
    ],
)
def test_export_bad_input_exits_2(tiny_run, tmp_path, capsys, args, reason):
    out = tmp_path / "p.out"
    argv = ["export", *(a.format(run=tiny_run) for a in args), "--out", str(out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert reason in err[-1]
    assert not out.exists()
