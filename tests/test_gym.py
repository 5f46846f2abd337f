"""The gymnasium single and vector envs: gymnasium's env checker, spaces, seeding, host
types, action validation, same-step auto-reset conventions, and the real dynamics
underneath (the scripted expert succeeds through the single env)."""

from __future__ import annotations

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from jaxogn import env
from jaxogn.env import CAUSE, EnvParams
from jaxogn.envs import wrappers
from jaxogn.envs.expert import expert_action
from jaxogn.envs.gym_env import OGNGymEnv, OGNVectorEnv

START_BASE = [0.0] * 8 + [-0.142857, 0.0, 0.0, 0.0]  # O_base hovering at (0, 0, 1)


@pytest.fixture(scope="module")
def single():
    return OGNGymEnv()


@pytest.fixture(scope="module")
def vector():
    return OGNVectorEnv(2)


@pytest.mark.filterwarnings("ignore:.*render modes.*")
def test_gymnasium_env_checker_passes(single):
    check_env(single)
    check_env(OGNGymEnv(action_type="discrete", observation="base"))


def test_spaces():
    tc = OGNGymEnv(observation="tc")
    assert tc.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    assert tc.observation_space == gym.spaces.Box(-1.0, 1.0, (16,), np.float32)
    discrete = OGNGymEnv(EnvParams(action_type="discrete"))
    assert discrete.action_space == gym.spaces.Discrete(9)
    assert discrete.observation_space.shape == (18,)
    with pytest.raises(ValueError, match="either params or keyword"):
        OGNGymEnv(EnvParams(), observation="tc")
    with pytest.raises(ValueError, match="observation"):
        OGNGymEnv(observation="pixels")


def test_reset_seeding_and_target_option(single):
    a, info_a = single.reset(seed=123)
    b, info_b = single.reset(seed=123)
    np.testing.assert_array_equal(a, b)
    assert info_a == info_b
    indices = {int(single.reset(seed=s)[1]["target_index"]) for s in range(12)}
    assert len(indices) > 3  # different seeds draw different targets
    obs, info = single.reset(options={"target_index": 4})
    assert info["target_index"] == 4
    np.testing.assert_allclose(single.state.target, [0.95, 0.0, 0.5], atol=1e-6)
    np.testing.assert_allclose(obs[:12], START_BASE, atol=1e-5)
    for bad in (24, -1, 2.0):
        with pytest.raises(ValueError, match="target_index"):
            single.reset(options={"target_index": bad})


def test_step_returns_host_types(single):
    single.reset(seed=0)
    key, state = single._key, single.state
    action = np.array([0.3, -0.2, 0.5, -1.0], np.float32)
    obs, reward, terminated, truncated, info = single.step(action)
    # The very transition of the pure ``jaxogn.env.step`` (same key and state).
    ref = env.step(jax.random.split(key)[1], state, jnp.asarray(action), single.params)
    np.testing.assert_allclose(obs, ref[0], atol=1e-6)
    assert reward == pytest.approx(float(ref[2]), abs=1e-5)
    assert (terminated, truncated) == (bool(ref[3]), bool(ref[4]))
    assert info.keys() == ref[5].keys()
    for k, v in ref[5].items():
        np.testing.assert_allclose(info[k], v, atol=1e-5, err_msg=k)
        assert info[k].dtype == v.dtype, k
    assert isinstance(obs, np.ndarray) and obs.dtype == np.float32 and obs.shape == (18,)
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    for key in ("r_dist", "r_ori", "r_elev", "r_pose", "r_vel", "r_penalty", "r_fail", "cause"):
        assert isinstance(info[key], np.generic), key
    assert info["position"].shape == (3,)
    expected = info["r_vel"] + 0.1 * info["r_pose"] + info["r_penalty"] + info["r_fail"]
    assert reward == pytest.approx(float(expected + info["r_success"]), abs=1e-5)


@pytest.mark.parametrize(
    "action",
    [np.zeros(3), np.zeros((1, 4)), [0.0, np.nan, 0.0, 0.0], [1.5, 0, 0, 0], ["a", "b", "c", "d"]],
)
def test_invalid_continuous_actions_raise(single, action):
    single.reset(seed=0)
    with pytest.raises(ValueError, match="continuous actions"):
        single.step(action)


def test_invalid_discrete_actions_raise():
    discrete = OGNGymEnv(action_type="discrete", observation="base")
    with pytest.raises(gym.error.ResetNeeded):
        discrete.step(0)
    discrete.reset(seed=0)
    for action in (9, -1, 2.0, np.array([1, 2])):
        with pytest.raises(ValueError, match="discrete actions"):
            discrete.step(action)
    assert discrete.step(np.int64(8))[0].shape == (12,)
    assert discrete.step(np.array([3]))[0].shape == (12,)


def test_expert_succeeds_through_the_gym_env(single):
    """The gym env runs the real dynamics and reward: the scripted expert, reading the
    env state, reaches the goal pose of target 13 (0.95, 0.95, 1.025)."""
    act = jax.jit(expert_action)
    single.reset(seed=5, options={"target_index": 13})
    for _ in range(125):  # <= 20 s of simulated time
        obs, reward, terminated, truncated, info = single.step(
            np.asarray(act(single.params, single.state))
        )
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert info["cause"] == CAUSE["success"]
    assert reward > 9.0


def test_vector_env_spaces_and_seeding(vector):
    assert vector.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert vector.action_space == gym.spaces.Box(-1.0, 1.0, (2, 4), np.float32)
    assert vector.observation_space.shape == (2, 18)
    assert OGNVectorEnv(3, action_type="discrete").action_space == gym.spaces.MultiDiscrete(
        [9, 9, 9]
    )
    a, _ = vector.reset(seed=9)
    b, _ = vector.reset(seed=9)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (2, 18) and a.dtype == np.float32
    for bad in (np.zeros((3, 4)), np.full((2, 4), 2.0)):
        with pytest.raises(ValueError, match="continuous actions"):
            vector.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        OGNVectorEnv(0)


def test_vector_env_same_step_auto_reset(vector, build):
    """Env 0 is outside the area for the second step (terminates), env 1 hovers on."""
    params = vector.params
    vector.reset(seed=0)
    states = build.stack(
        [
            build.state(params, (1.3, 0.0, 1.0), (0.95, 0.0, 1.0), yaw=np.pi, outside_count=1),
            build.state(params, (0.0, 0.0, 1.0), (0.95, 0.0, 1.025)),
        ]
    )
    vector.state = wrappers.AutoResetState(states, jnp.array([3.0, 0.0]), jnp.array([7, 0]))
    obs, reward, terminated, truncated, info = vector.step(np.zeros((2, 4), np.float32))
    np.testing.assert_array_equal(terminated, [True, False])
    np.testing.assert_array_equal(truncated, [False, False])
    # Env 0 restarted: its observation is the new episode's first; the last one of the
    # ended episode (x = 1.3 m clipped to 1) is in final_obs.
    np.testing.assert_allclose(obs[0, :12], START_BASE, atol=1e-5)
    np.testing.assert_array_equal(info["_final_obs"], [True, False])
    assert info["final_obs"][1] is None
    np.testing.assert_allclose(info["final_obs"][0][6:9], [1.0, 0.0, -0.142857], atol=2e-3)
    final = info["final_info"]
    assert final["cause"][0] == CAUSE["outside"]
    np.testing.assert_array_equal(final["_cause"], [True, False])
    np.testing.assert_array_equal(info["_cause"], [False, True])
    assert info["cause"][1] == CAUSE["running"]
    np.testing.assert_array_equal(info["_episode"], [True, False])
    assert info["episode"]["l"][0] == 8
    assert info["episode"]["r"][0] == pytest.approx(3.0 + reward[0], abs=1e-5)
    assert "final_observation" not in info
    # The next step continues both envs from their current states.
    obs2, *_ = vector.step(np.zeros((2, 4), np.float32))
    assert int(vector.state.env.steps[0]) == 1 and int(vector.state.env.steps[1]) == 2
    assert np.all(np.isfinite(obs2))


# ---- gymnasium ids ---------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:.*render modes.*")
@pytest.mark.parametrize(
    "env_id,observation", [("jaxogn/OGN-v0", "ts"), ("jaxogn/OGN-TC-v0", "tc")]
)
def test_gym_make_registered_ids(env_id, observation):
    import jaxogn  # noqa: F401 - registers the ids
    from jaxogn.envs.registration import MAX_EPISODE_STEPS

    made = gym.make(env_id)
    assert made.spec.id == env_id and made.spec.max_episode_steps == MAX_EPISODE_STEPS
    assert made.unwrapped.params.observation == observation
    check_env(made.unwrapped)
    obs, _ = made.reset(seed=0)
    assert made.observation_space.contains(obs)
    params = made.unwrapped.params
    shortest_step = params.k_min * params.control_period
    assert round(params.task.episode_time / shortest_step) == MAX_EPISODE_STEPS
    vector = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    assert vector.num_envs == 2 and vector.single_observation_space == made.observation_space
