"""The authors' protocol (``jaxogn.protocol``): each field changes what it should and
nothing else, and the paper's protocol is what it was before the fields existed."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import LOOP_ROUNDOFF, TINY_CHUNKS, assert_trees_close, tiny_config, train_chunks

from jaxogn import env, protocol
from jaxogn.agents import make_agent
from jaxogn.config import ConfigError, TrainConfig, hparams_of, make_config
from jaxogn.task.params import TaskParams
from jaxogn.task.reward import authors_shaping, reward_terms
from jaxogn.task.sensors import sensor_activations
from jaxogn.training.evaluate import NavigationEvaluation, capped, run_episodes
from jaxogn.training.trainer import make_train

DATA = Path(__file__).parent / "data"

#: What each field of the authors' protocol sets, written out here (not read from
#: ``jaxogn.protocol``) for TD3-AmelPredSto: (section, field) -> value.
EXPECTED = {
    "success_truncates": {("task", "success_truncates"): True},
    "reward": {("task", "authors_reward"): True},
    "success_test": {("task", "authors_success"): True},
    "still_counter": {("task", "still_consecutive"): True},
    "observation": {("task", "normalise_obs"): False},
    "eval_steps": {("run", "eval_max_steps"): 60},
    "batch_size": {("agent", "batch_size"): 128},
    "init": {("agent", "authors_init"): True},
    "target_cadence": {("repr", "target_delayed"): True},
    "separate_samples": {("repr", "separate_samples"): True},
}


def fields(config: TrainConfig) -> dict:
    """(section, field) -> value of every setting of a config ('task': its overrides)."""
    out = {("run", k): v for k, v in config.to_dict().items() if k not in ("agent", "repr")}
    del out[("run", "task")], out[("run", "protocol")]
    out.update({("agent", k): v for k, v in dataclasses.asdict(config.agent).items()})
    out.update({("repr", k): v for k, v in dataclasses.asdict(config.repr).items()})
    out.update({("task", k): v for k, v in config.task.items()})
    return out


def changed(name: str, algo="td3", repr_kind="amelpred-sto") -> dict:
    paper = fields(make_config(algo, repr_kind, "paper"))
    other = fields(make_config(algo, repr_kind, "paper", protocol=name))
    return {k: v for k, v in other.items() if paper.get(k) != v}


def test_protocol_names_parse_with_one_line_errors():
    assert protocol.parse("paper") == ()
    assert set(protocol.parse("authors")) == set(EXPECTED)
    assert protocol.parse("authors:batch_size,init") == ("batch_size", "init")
    for bad in ("xyz", "paper:init", "authors:", "authors:nope", "authors:init,init"):
        with pytest.raises(ValueError) as e:
            protocol.parse(bad)
        assert "\n" not in str(e.value)
    with pytest.raises(ConfigError):
        make_config("td3", "none", "paper", protocol="authors:nope")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_authors_field_alone_changes_its_settings_and_nothing_else(name):
    assert changed(f"authors:{name}") == EXPECTED[name]


def test_the_authors_protocol_is_every_field_and_is_recorded():
    expected = {k: v for d in EXPECTED.values() for k, v in d.items()}
    assert changed("authors") == expected
    config = make_config("td3", "amelpred-sto", "paper", protocol="authors")
    again = TrainConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again.protocol == "authors"


def test_fields_apply_where_the_authors_code_does_it():
    # the delayed target encoder is TD3's (SAC moves it every update); separate samples
    # are AmelPredSto's; a run without a representation has neither
    assert ("repr", "target_delayed") not in changed("authors", "sac", "amelpred-sto")
    assert ("repr", "separate_samples") not in changed("authors", "td3", "amelpred-det")
    assert not {k for k in changed("authors", "td3", "none") if k[0] == "repr"}
    assert changed("authors", "dqn", "none")[("agent", "batch_size")] == 128


def test_train_help_names_the_protocol_and_a_bad_one_exits_2(tmp_path):
    run = lambda *a: subprocess.run(
        [sys.executable, "-m", "jaxogn.cli.main", "train", *a],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert "--protocol paper|authors" in run("--help").stdout
    bad = run("--protocol", "authors:nope", "--out", str(tmp_path / "r"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


# ---- the env's switches ------------------------------------------------------------------
TASK = TaskParams()
TARGET = jnp.array([1.0, 0.0, 1.0])


def shaping(prev_pos, pos, yaw=0.0, target=TARGET, still=False):
    terms = reward_terms(TASK, jnp.asarray(prev_pos), jnp.asarray(pos), yaw, target, 0.192)
    moved = jnp.linalg.norm(jnp.asarray(pos) - jnp.asarray(prev_pos))
    prev = jnp.linalg.norm(target - jnp.asarray(prev_pos))
    return float(authors_shaping(TASK, terms, prev, moved, jnp.bool_(still)))


def test_authors_shaping_by_hand():
    d_goal = 0.345
    # 1 cm closer, facing the target, level: v = 0.01 / 0.02, o = el = 1
    r_dist = -abs(1 - 0.99 / d_goal)
    assert shaping([0, 0, 1], [0.01, 0, 1]) == pytest.approx(0.5 + 0.1 * r_dist, abs=1e-5)
    # facing sideways: o = 1/2 scales r_vel and adds (o - 1) to the pose term
    side = shaping([0, 0, 1], [0.01, 0, 1], yaw=np.pi / 2)
    assert side == pytest.approx(0.25 + 0.1 * (r_dist - 0.5), abs=1e-5)
    # 5 cm closer saturates at 1; a move under 0.1 mm counts as none
    r_dist5 = -abs(1 - 0.95 / d_goal)
    assert shaping([0, 0, 1], [0.05, 0, 1]) == pytest.approx(1 + 0.1 * r_dist5, abs=1e-5)
    assert shaping([0, 0, 1], [5e-5, 0, 1]) == pytest.approx(0.1 * -abs(1 - 0.99995 / d_goal))
    # a penalty replaces the shaping, and the penalties add up
    assert shaping([1.1, 0, 1], [1.2, 0, 1], target=jnp.array([0.9, 0, 1.0])) == -2.0
    outside_still = shaping(
        [1.2, 0, 1], [1.2005, 0, 1], target=jnp.array([0.9, 0, 1.0]), still=True
    )
    assert outside_still == -4.0
    # in the goal zone the closeness of both distances replaces r_vel
    d0, d1 = 0.36, 0.35
    inside = shaping([1 - d0, 0, 1], [1 - d1, 0, 1])
    close = (1 - abs(1 - d0 / d_goal)) * (1 - abs(1 - d1 / d_goal))
    assert inside == pytest.approx(close + 0.1 * -abs(1 - d1 / d_goal), abs=1e-5)


def test_authors_success_test_uses_the_cosine_orientation_factor():
    # at the goal distance, level, 20 degrees off: the paper's 1 - 20/180 = 0.889 fails,
    # the authors' (1 + cos 20 deg) / 2 = 0.970 passes the same 0.95
    pos = jnp.array([1 - 0.345, 0.0, 1.0])
    yaw = np.deg2rad(20.0)
    for authors, success in ((False, False), (True, True)):
        task = dataclasses.replace(TASK, authors_success=authors)
        assert bool(reward_terms(task, pos, pos, yaw, TARGET, 0.192)["goal_pose"]) == success


@pytest.fixture(scope="module")
def step():
    return jax.jit(env.step)


@pytest.mark.parametrize("consecutive", [False, True])
def test_still_counter_restarts_at_a_move_only_when_consecutive(build, step, consecutive):
    params = env.make(task={"still_consecutive": consecutive}, k_min=6, k_max=6)
    far = [1.0, 0.0, 1.0]
    state = build.state(params, [0.0, 0.0, 1.0], far, still_time=4.0)
    key = jax.random.PRNGKey(0)
    _, hover, *_ = step(key, state, jnp.zeros(4), params)
    assert float(hover.still_time) == pytest.approx(4.0 + 6 * 0.032)  # still: it adds up
    _, moved, *_ = step(key, state, jnp.array([1.0, 0.0, 0.0, 0.0]), params)
    assert float(moved.still_time) == (0.0 if consecutive else 4.0)


def test_raw_observation_is_in_physical_units(build):
    pos, target, vel = [0.5, -0.3, 1.2], [-0.9, 0.4, 1.6], [0.1, -0.2, 0.05]
    for kind, tail in (("ts", 6), ("tc", 4)):
        norm = env.make(observation=kind)
        raw = env.make(observation=kind, task={"normalise_obs": False})
        state = build.state(raw, pos, target, yaw=0.3, vel=vel)
        obs = env.observation(raw, state)
        np.testing.assert_allclose(obs[:3], [0.0, 0.0, 0.3], atol=1e-6)
        np.testing.assert_allclose(obs[6:12], [*pos, *vel], atol=1e-6)
        if kind == "ts":
            a = sensor_activations(raw.task, jnp.asarray(pos), 0.3, jnp.asarray(target))
            np.testing.assert_allclose(obs[12:], a, atol=1e-6)
            assert float(a.min()) >= 0 and float(a.max()) <= 1
        else:
            eta = np.arctan2(target[1] - pos[1], target[0] - pos[0])
            np.testing.assert_allclose(obs[12:], [eta, *target], atol=1e-6)
        # the paper's observation is unchanged: scaled into [-1, 1]
        paper = env.observation(norm, state)
        assert paper.shape == obs.shape and float(jnp.max(jnp.abs(paper))) <= 1.0
        np.testing.assert_allclose(
            paper[6:9],
            2 * (np.array(pos) - [-1.15, -1.15, 0.25]) / np.array([2.3, 2.3, 1.75]) - 1,
            atol=1e-6,
        )
        assert obs.shape[0] == 12 + tail


# ---- success as truncation, in the trainer ------------------------------------------------
#: One target at the goal distance straight ahead of the start, 2 s episodes: random
#: actions often end an episode in success; no updates (random actions throughout).
NEAR = dict(
    num_seeds=1,
    total_steps=300,
    chunk_steps=300,
    learning_starts=300,
    buffer_capacity=512,
    eval_chunks=(1,),
    eval_trials=1,
    task={"targets": [[0.345, 0.0, 1.0]], "episode_time": 2.0},
)


def test_success_truncation_stores_done_0_and_resets(tmp_path):
    """Both points of one program (a per-run switch) fly the same random actions; only
    the stored ``terminated`` of success transitions differs, and after a success the
    next episode starts from the reset observation."""
    config = make_config("td3", "none", "smoke", **NEAR)
    trainer = make_train(config, sweep={"success_truncates": [0.0, 1.0]})
    state, _ = trainer.chunk(trainer.init())
    buf = jax.tree.map(np.asarray, state.seeds.buffer.data)
    n = 300
    success = buf["reward"][0, :n] > 5.0  # the +10 of a success
    assert success.sum() >= 3
    for key in ("obs", "action", "reward", "next_obs"):
        np.testing.assert_array_equal(buf[key][0, :n], buf[key][1, :n])
    np.testing.assert_array_equal(buf["terminated"][0, :n][success], True)
    np.testing.assert_array_equal(buf["terminated"][1, :n][success], False)
    np.testing.assert_array_equal(
        buf["terminated"][0, :n][~success], buf["terminated"][1, :n][~success]
    )
    reset_obs = env.reset_to_target(trainer.env, 0)[0]
    after = np.flatnonzero(success[: n - 1]) + 1
    np.testing.assert_allclose(buf["obs"][1, after], np.broadcast_to(reset_obs, (len(after), 18)))


# ---- the agent's switches -------------------------------------------------------------------
@pytest.fixture(scope="module")
def sto():
    """A small TD3-AmelPredSto agent, a batch, and its jitted update (hparams traced)."""
    config = make_config("td3", "amelpred-sto", "smoke")
    agent = make_agent(config.agent, config.repr, 18, 4)
    hp = hparams_of(config.agent, config.repr)
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    batch = {
        "obs": jax.random.uniform(k[0], (32, 18), minval=-1, maxval=1),
        "action": jax.random.uniform(k[1], (32, 4), minval=-1, maxval=1),
        "reward": jnp.ones(32),
        "next_obs": jax.random.uniform(k[2], (32, 18), minval=-1, maxval=1),
        "terminated": jnp.zeros(32, bool),
    }
    update = jax.jit(agent.update, static_argnums=(3,))
    return agent, hp, batch, update


def _diff(a, b) -> float:
    return max(
        float(jnp.max(jnp.abs(x - y)))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def test_critic_gradient_gate_stops_the_critic_at_the_encoder(sto):
    agent, hp, batch, update = sto
    key = jax.random.PRNGKey(1)
    for gate, moves in ((1.0, True), (0.0, False)):
        state = agent.init(
            jax.random.PRNGKey(2), {**hp, "repr_coef": 0.0, "repr_critic_grad": gate}
        )
        new, _ = update(state, batch, key, 0)
        assert (_diff(new.params["repr"]["encoder"], state.params["repr"]["encoder"]) > 0) == moves
        assert _diff(new.params["critic"], state.params["critic"]) > 0


def test_delayed_target_encoder_moves_with_the_actor_step(sto):
    agent, hp, batch, update = sto
    tau = hp["repr_tau"]
    for delayed in (0.0, 1.0):
        state = agent.init(jax.random.PRNGKey(2), {**hp, "repr_target_delayed": delayed})
        first, _ = update(state, batch, jax.random.PRNGKey(1), 0)  # TD3: no actor step
        moved = _diff(first.target["repr"], state.target["repr"]) > 0
        assert moved == (delayed == 0.0)
        second, _ = update(first, batch, jax.random.PRNGKey(3), 1)  # the actor step
        want = jax.tree.map(
            lambda o, t: tau * o + (1 - tau) * t,
            {k: second.params["repr"][k] for k in second.target["repr"]},
            first.target["repr"],
        )
        assert _diff(second.target["repr"], want) < 1e-6


def test_separate_samples_give_the_critic_a_sample_of_its_own(sto):
    agent, hp, batch, _ = sto
    state = agent.init(jax.random.PRNGKey(2), hp)
    online, target = state.params["repr"], state.target["repr"]
    args = (online, target, batch["obs"], batch["action"], batch["next_obs"], jax.random.PRNGKey(4))
    shared, loss, _ = agent.repr.forward(*args, {**hp, "repr_separate_samples": 0.0})
    own, loss_own, _ = agent.repr.forward(*args, {**hp, "repr_separate_samples": 1.0})
    assert float(loss) == float(loss_own)  # the loss keeps its sample
    assert float(jnp.max(jnp.abs(shared - own))) > 1e-3
    # each is tanh of a sample of the same Gaussian: same mean within noise
    assert abs(float(jnp.mean(shared)) - float(jnp.mean(own))) < 0.05


def _dense(tree):
    if "kernel" in tree and "bias" in tree:
        yield tree
        return
    for sub in tree.values():
        if isinstance(sub, dict):
            yield from _dense(sub)


def test_authors_initialisation_has_the_stated_distributions():
    config = make_config("td3", "amelpred-sto", "paper")
    agent = make_agent(config.agent, config.repr, 18, 4)
    hp = hparams_of(config.agent, config.repr)
    ours = agent.init(jax.random.PRNGKey(0), hp)
    authors = agent.init(jax.random.PRNGKey(0), {**hp, "authors_init": 1.0})
    for name in ("actor", "critic"):
        for layer in _dense(authors.params[name]):
            w, b = np.asarray(layer["kernel"]), np.asarray(layer["bias"])
            fan_in = w.shape[-2]
            assert np.abs(w).max() <= 1 / np.sqrt(fan_in) and np.abs(b).max() <= 1 / np.sqrt(fan_in)
            if w[..., 0, 0].size * w.shape[-2] * w.shape[-1] >= 60_000:  # PyTorch's U(+-1/sqrt(n))
                assert np.var(w) == pytest.approx(1 / (3 * fan_in), rel=0.03)
                assert np.abs(b).max() > 0
        # the paper protocol's hidden layers: orthogonal, gain sqrt 2, zero bias
        first = next(_dense(ours.params[name]))
        w = np.asarray(first["kernel"]).reshape(-1, *first["kernel"].shape[-2:])[0]
        gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
        np.testing.assert_allclose(gram, 2 * np.eye(len(gram)), atol=1e-4)
    for layer in _dense(authors.params["repr"]):  # orthogonal gain 1, zero bias
        w = np.asarray(layer["kernel"])
        gram = w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w
        np.testing.assert_allclose(gram, np.eye(len(gram)), atol=1e-4)
        assert not np.any(np.asarray(layer["bias"]))
    # targets start as copies; LayerNorm keeps scale 1
    assert _diff(authors.target["critic"], authors.params["critic"]) == 0
    assert _diff(authors.target["repr"]["encoder"], authors.params["repr"]["encoder"]) == 0
    assert _diff(ours.params["repr"]["encoder"], authors.params["repr"]["encoder"]) > 0


# ---- the capped evaluation -----------------------------------------------------------------
def test_capped_view_by_hand():
    result = {
        "length": jnp.array([5, 10, 11, 60]),
        "success": jnp.array([True, True, True, False]),
        "cause": jnp.array([1, 1, 1, 6]),
        "return": jnp.array([9.0, 8.0, 7.0, -3.0]),
        "final_distance": jnp.array([0.3, 0.3, 0.3, 1.0]),
        "cap_return": jnp.array([9.0, 8.0, -1.0, -0.5]),
        "cap_distance": jnp.array([0.3, 0.3, 0.5, 0.9]),
    }
    out = capped(result, 10)
    np.testing.assert_array_equal(out["success"], [True, True, False, False])
    np.testing.assert_array_equal(out["length"], [5, 10, 10, 10])
    np.testing.assert_array_equal(
        out["cause"], [1, 1, env.CAUSE["time_limit"], env.CAUSE["time_limit"]]
    )
    np.testing.assert_array_equal(out["return"], [9.0, 8.0, -1.0, -0.5])
    np.testing.assert_allclose(out["final_distance"], [0.3, 0.3, 0.5, 0.9], rtol=1e-6)


def test_capped_carries_match_a_plain_rollout():
    """The return and distance after ``cap`` steps against a Python loop over the same
    episode (same keys), for a fixed forward-and-turn policy."""
    params = env.make()
    action = jnp.array([0.6, 0.0, 0.1, 0.3])
    policy = lambda obs: jnp.broadcast_to(action, (obs.shape[0], 4))
    key, cap = jax.random.PRNGKey(7), 12
    out = jax.jit(lambda k: run_episodes(params, policy, k, 1, cap))(key)
    n = 24
    for i in (0, 13):
        _, state = env.reset_to_target(
            params, i, jax.random.split(jax.random.fold_in(key, 1), n)[i]
        )
        total, dist = 0.0, float(jnp.linalg.norm(state.target - state.sim.body.pos))
        keys = jax.random.split(key, 375)
        for t in range(cap):
            _, state, r, term, trunc, info = env.step(
                jax.random.split(keys[t], n)[i], state, action, params
            )
            total, dist = total + float(r), float(info["distance"])
            if term or trunc:
                break
        assert float(out["cap_return"][i, 0]) == pytest.approx(total, abs=1e-4)
        assert float(out["cap_distance"][i, 0]) == pytest.approx(dist, abs=1e-5)
    views = NavigationEvaluation(max_steps=cap).summarise(
        jax.tree.map(lambda x: x[None], out), params
    )
    assert float(views["cap_steps"][0]) == cap
    assert float(views["return"][0]) == pytest.approx(float(jnp.mean(out["cap_return"])), abs=1e-5)


# ---- the paper's protocol, unchanged -------------------------------------------------------
def _vector_isa() -> str:
    """The x86 vector instruction set XLA:CPU compiles for on this host ('avx512' or
    'avx2', from /proc/cpuinfo), else 'unknown'. Its float rounding differs between the
    two (measured: 4.8e-4 relative in the actor loss after 100 updates), so the
    first-chunk anchor is kept per instruction set."""
    try:
        flags = Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return "unknown"
    return "avx512" if "avx512f" in flags else "avx2" if "avx2" in flags else "unknown"


def test_paper_first_chunk_is_what_it_was_before_the_protocol_fields():
    """TD3-AmelPredSto at the paper preset (2 seeds, a 300-step chunk with 100 updates,
    one evaluation), against the numbers the code gave before ``jaxogn.protocol``
    existed: ``tests/data/paper_first_chunk/<isa>.json``, this config run on the code of
    commit acfc589 (avx512: an Intel Xeon development CPU, 2026-12-17; avx2: an AMD EPYC,
    2026-12-21, where acfc589 and today's code give bit-identical numbers). The
    tolerance is for rounding within one instruction set; across the two the numbers
    differ by up to 5e-4, and a changed program moves them by far more."""
    anchor = DATA / "paper_first_chunk" / f"{_vector_isa()}.json"
    if not anchor.exists():
        pytest.skip(f"no first-chunk anchor for this CPU ({_vector_isa()}): record {anchor}")
    want = json.loads(anchor.read_text())
    config = make_config(
        "td3",
        "amelpred-sto",
        "paper",
        num_seeds=2,
        total_steps=300,
        chunk_steps=300,
        learning_starts=200,
        buffer_capacity=512,
        eval_chunks=(1,),
        eval_trials=1,
    )
    trainer = make_train(config)
    state, logs = trainer.chunk(trainer.init())
    summary = trainer.evaluation.summarise(trainer.evaluate(state), trainer.env)
    got = {
        "losses": {k: np.asarray(v) for k, v in logs["losses"].items()},
        "episodes": np.asarray(logs["episodes"]),
        "episode_return": np.asarray(logs["episode_return"]),
        "params_abs_sum": [
            float(np.abs(np.asarray(x, np.float64)).sum())
            for x in jax.tree.leaves(state.seeds.agent.params)
        ],
        "eval": {k: np.asarray(summary[k]) for k in ("sr", "spl", "dts", "return")},
    }
    assert set(got["losses"]) == set(want["losses"])
    for k, v in want["losses"].items():
        np.testing.assert_allclose(got["losses"][k], v, rtol=1e-5, atol=1e-7, err_msg=k)
    np.testing.assert_array_equal(got["episodes"], want["episodes"])
    np.testing.assert_allclose(got["episode_return"], want["episode_return"], rtol=1e-5)
    np.testing.assert_allclose(got["params_abs_sum"], want["params_abs_sum"], rtol=1e-5)
    for k, v in want["eval"].items():
        np.testing.assert_allclose(got["eval"][k], v, rtol=1e-5, atol=1e-7, err_msg=k)


def test_fused_loop_equals_the_reference_loop_over_protocol_arms():
    """The accelerators' loop over arms whose task switches differ per run (traced)
    computes what the CPU's reference loop does (the GPU arms' programs)."""
    config = tiny_config("td3", "amelpred-sto")
    switches = "success_truncates=1;authors_reward=1;authors_success=1;still_consecutive=1"
    sweep = [{}, {n: float(v) for n, v in (kv.split("=") for kv in switches.split(";"))}]
    sweep[1] |= {"normalise_obs": 0.0, "repr_target_delayed": 1.0, "repr_critic_grad": 0.0}
    runs = []
    for loop in ("reference", "fused"):
        trainer = make_train(config, sweep=sweep, loop=loop)
        assert set(trainer.swept_task_switches) == {
            "success_truncates",
            "authors_reward",
            "authors_success",
            "still_consecutive",
            "normalise_obs",
        }
        state, logs = train_chunks(trainer, trainer.init(), TINY_CHUNKS)
        runs.append(jax.device_get((logs, state.seeds.agent)))
    assert_trees_close(runs[0], runs[1], LOOP_ROUNDOFF)
    # the arms differ: the switches reach the env and the agent
    losses = runs[0][0][-1]["losses"]["critic_loss"]
    assert not np.allclose(losses[:2], losses[2:])
