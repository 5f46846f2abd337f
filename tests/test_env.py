"""The OGN task and env: targets, actions, the area constraint, reset, every
termination cause at constructed states, the auto-reset wrapper, jit/vmap/grad safety
and parameter validation (spec ``env.md``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn import env
from jaxogn.env import CAUSE, CAUSES, EnvParams
from jaxogn.envs import wrappers
from jaxogn.sim.vehicle import VehicleParams
from jaxogn.task.params import (
    DISCRETE_ACTIONS,
    PAPER_REAL_WORLD_TARGETS,
    TaskParams,
    action_to_command,
    constrain_command,
)

PARAMS = EnvParams()
W72 = float(np.deg2rad(72.0))  # 1.256637 rad/s


# --- targets and actions -----------------------------------------------------------------


def test_24_targets_in_documented_order():
    # Each level clockwise seen from above, starting at -x (atan2 = pi), levels bottom up.
    ring = [
        (-0.95, 0.0),
        (-0.95, 0.95),
        (0.0, 0.95),
        (0.95, 0.95),
        (0.95, 0.0),
        (0.95, -0.95),
        (0.0, -0.95),
        (-0.95, -0.95),
    ]
    expected = [(x, y, z) for z in (0.5, 1.025, 1.55) for x, y in ring]
    np.testing.assert_allclose(TaskParams().targets, expected, atol=1e-6)
    for target in PAPER_REAL_WORLD_TARGETS:
        assert target in expected


def test_discrete_actions_are_noop_and_each_component_limit_alone():
    expected = [
        [0, 0, 0, 0],
        [-0.5, 0, 0, 0],
        [0.5, 0, 0, 0],
        [0, -0.5, 0, 0],
        [0, 0.5, 0, 0],
        [0, 0, -0.5, 0],
        [0, 0, 0.5, 0],
        [0, 0, 0, -W72],
        [0, 0, 0, W72],
    ]
    assert DISCRETE_ACTIONS.shape == (9, 4)
    task = TaskParams()
    commands = jax.vmap(lambda a: action_to_command(task, a, True))(jnp.arange(9))
    np.testing.assert_allclose(commands, expected, atol=1e-6)
    assert PARAMS.replace(action_type="discrete").action_dim == 9


def test_continuous_action_scaling_and_clipping():
    task = TaskParams()
    out = action_to_command(task, jnp.array([1.0, -0.5, 0.25, -1.0]), False)
    np.testing.assert_allclose(out, [0.5, -0.25, 0.125, -W72], atol=1e-6)
    out = action_to_command(task, jnp.array([3.0, jnp.nan, -7.0, 0.5]), False)
    np.testing.assert_allclose(out, [0.5, 0.0, -0.5, 0.5 * W72], atol=1e-6)


@pytest.mark.parametrize(
    ("pos", "yaw", "command", "expected"),
    [
        # Inside the area nothing changes.
        ((1.0, -1.0, 1.9), 0.0, (0.3, -0.2, 0.4, 0.5), (0.3, -0.2, 0.4, 0.5)),
        # Beyond +x: the forward (outward) part goes, sideways, vertical and yaw stay.
        ((1.2, 0.0, 1.0), 0.0, (0.3, 0.2, 0.1, 0.5), (0.0, 0.2, 0.1, 0.5)),
        # Beyond +x but commanded back inward: kept.
        ((1.2, 0.0, 1.0), 0.0, (-0.3, 0.2, 0.1, 0.5), (-0.3, 0.2, 0.1, 0.5)),
        # Below the floor: only a descent is zeroed.
        ((0.0, 0.0, 0.2), 0.0, (0.1, 0.1, -0.3, 0.0), (0.1, 0.1, 0.0, 0.0)),
        ((0.0, 0.0, 0.2), 0.0, (0.1, 0.1, 0.3, 0.0), (0.1, 0.1, 0.3, 0.0)),
        # Above the ceiling and beyond -y: a climb and a world -y motion are zeroed.
        ((0.0, -1.2, 2.1), 0.0, (0.2, -0.3, 0.4, 0.0), (0.2, 0.0, 0.0, 0.0)),
        # Heading +90 deg beyond +x: body -y is world +x (outward), body +x is world +y.
        ((1.2, 0.0, 1.0), np.pi / 2, (0.3, -0.4, 0.0, 0.0), (0.3, 0.0, 0.0, 0.0)),
        # Heading 45 deg beyond +x: body (0.4, 0) = world (0.282843, 0.282843); the world x
        # part goes, world (0, 0.282843) is body (0.2, 0.2).
        ((1.2, 0.0, 1.0), np.pi / 4, (0.4, 0.0, 0.0, 0.0), (0.2, 0.2, 0.0, 0.0)),
    ],
)
def test_action_constraint_zeroes_exactly_the_outward_components(pos, yaw, command, expected):
    task = TaskParams()
    out = constrain_command(task, jnp.asarray(command), jnp.asarray(pos), jnp.float32(yaw))
    np.testing.assert_allclose(out, expected, atol=1e-6)
    off = constrain_command(
        task.replace(constrain_actions=False), jnp.asarray(command), jnp.asarray(pos), yaw
    )
    np.testing.assert_allclose(off, command, atol=1e-6)


# --- reset -------------------------------------------------------------------------------


def test_reset_starts_hovering_at_the_start_pose():
    obs, state = env.reset_to_target(PARAMS.replace(observation="tc"), 0)
    body = state.sim.body
    np.testing.assert_allclose(body.pos, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(body.quat, [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(body.vel, 0.0)
    np.testing.assert_allclose(body.omega, 0.0)
    assert int(state.steps) == 0 and float(state.time) == 0.0 and float(state.still_time) == 0.0
    assert int(state.outside_count) == 0 and int(state.risk_count) == 0
    np.testing.assert_allclose(state.target, [-0.95, 0.0, 0.5], atol=1e-6)
    # O_TC: attitude, rates, velocity 0; z = 1 scales to 2 (0.75) / 1.75 - 1 = -0.142857;
    # bearing to (-0.95, 0) is pi (eta / pi = 1); target (-0.95, 0, 0.5) scaled.
    base = [0.0] * 8 + [-0.142857, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(obs, base + [1.0, -0.826087, 0.0, -0.714286], atol=1e-5)


def test_reset_draws_targets_uniformly():
    keys = jax.random.split(jax.random.key(0), 2400)
    _, states = jax.jit(jax.vmap(lambda k: env.reset(k, PARAMS)))(keys)
    counts = np.bincount(np.asarray(states.target_index), minlength=24)
    assert counts.shape == (24,)
    assert counts.min() > 50 and counts.max() < 150  # expected 100 each, sd 9.8
    targets = np.asarray(PARAMS.task.targets)[np.asarray(states.target_index)]
    np.testing.assert_allclose(states.target, targets)


# --- terminations and rewards at constructed states --------------------------------------

N_CASES = 16  # every batch is padded to this size so that one compiled step serves all
GOAL_T = (0.95, 0.0, 1.0)  # a target; the goal pose is 0.345 m short of it along -x
FAR_T = (0.95, 0.0, 1.025)
START = (0.0, 0.0, 1.0)
OUT = dict(pos=(1.3, 0.0, 1.0), target=GOAL_T, yaw=np.pi)
RISK = dict(pos=(0.0, 0.85, 0.5), target=(0.0, 0.95, 0.5), yaw=np.pi / 2)
GOAL = dict(pos=(0.605, 0.0, 1.0), target=GOAL_T, yaw=0.0)
CORNER = dict(pos=(0.5, 0.5, 1.5), target=FAR_T, yaw=0.0)

# name: (state fields, cause, terminated, truncated, expected reward or None).
# Rewards: r_vel ~ 0 (the vehicle hovers), 0.1 r_pose at the constructed pose, -2 for a
# step outside / in the risk zone, -2 more on a failure, +10 on success.
#   START -> FAR_T: d = 0.950329, r_dist = -1.754576, r_elev = -0.016749: 0.1 r_pose = -0.177133
#   OUT: d = 0.35 facing the target: r_dist = -0.014493                  -> -0.001449
#   RISK: d = 0.1 facing the target: r_dist = -0.710145                  -> -0.071015
#   GOAL at the goal pose: 0; facing away (yaw pi) r_ori = -1            -> -0.1
#   CORNER -> FAR_T: r_dist -1.386909, r_ori -0.266738, r_elev -0.391412 -> -0.204506
CASES = {
    "running": (dict(pos=START, target=FAR_T), "running", False, False, -0.177133),
    "outside_once": (dict(OUT), "running", False, False, -2.001449),
    "outside_twice": (dict(OUT, outside_count=1), "outside", True, False, -4.001449),
    "risk_once": (dict(RISK), "running", False, False, -2.071015),
    "risk_twice": (dict(RISK, risk_count=1), "risk", True, False, -4.071015),
    "stalled": (dict(pos=START, target=FAR_T, still_time=4.9), "stalled", True, False, -2.177133),
    "still_in_goal_zone": (dict(GOAL, yaw=np.pi, still_time=4.9), "running", False, False, -0.1),
    "moving": (
        dict(pos=START, target=FAR_T, vel=(0.5, 0, 0), still_time=4.9),
        "running",
        0,
        0,
        None,
    ),
    "success": (dict(GOAL), "success", True, False, 10.0),
    "success_but_stalled": (dict(GOAL, still_time=5.0), "stalled", True, False, -2.0),
    "time_limit": (dict(CORNER, time=59.9), "time_limit", False, True, -0.204506),
    "time_left": (dict(CORNER, time=59.0), "running", False, False, -0.204506),
    "outside_at_time_limit": (dict(OUT, outside_count=1, time=59.9), "outside", True, False, None),
    "outside_over_risk": (
        dict(pos=(1.2, 0.0, 1.0), target=(1.1, 0.0, 1.0), yaw=np.pi, outside_count=1, risk_count=1),
        "outside",
        True,
        False,
        -4.071015,
    ),
    "risk_over_stalled": (dict(RISK, risk_count=1, still_time=4.9), "risk", True, False, -4.071015),
}
# A vehicle with huge inertia cannot right itself within a step: it stays flipped.
INERT = PARAMS.replace(vehicle=VehicleParams(inertia=(1.0, 1.0, 1.0)))
FLIP_CASES = {
    "flipped": (dict(pos=(0.0, 0.0, 1.5), target=FAR_T, roll=2.5), "flipped", True, False, None),
    "flipped_over_outside": (
        dict(pos=(1.3, 0.0, 1.5), target=GOAL_T, roll=2.5, outside_count=1),
        "flipped",
        True,
        False,
        None,
    ),
}
TRUNCATES = PARAMS.replace(task=TaskParams(success_truncates=True))
TRUNC_CASES = {"success_truncates": (dict(GOAL), "success", False, True, 10.0)}


@pytest.fixture(scope="module")
def batched_step():
    """``env.step`` jitted and vmapped over (key, state, action) with shared params."""
    return jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))


def run_cases(batched_step, build, params, cases):
    """Step every constructed case once with a zero action: dict name -> outputs (numpy)."""
    states = [build.state(params, **fields) for fields, *_ in cases.values()]
    states = build.stack(states + [states[0]] * (N_CASES - len(states)))
    keys = jax.random.split(jax.random.key(7), N_CASES)
    out = jax.tree.map(np.asarray, batched_step(keys, states, jnp.zeros((N_CASES, 4)), params))
    obs, new, reward, terminated, truncated, info = out
    results = {}
    for i, name in enumerate(cases):
        pick = lambda tree, i=i: jax.tree.map(lambda x: x[i], tree)
        results[name] = dict(
            state=pick(new),
            reward=reward[i],
            terminated=terminated[i],
            truncated=truncated[i],
            info=pick(info),
            before=pick(states),
        )
    return results


@pytest.fixture(scope="module")
def case_results(batched_step, build):
    results = run_cases(batched_step, build, PARAMS, CASES)
    results.update(run_cases(batched_step, build, INERT, FLIP_CASES))
    results.update(run_cases(batched_step, build, TRUNCATES, TRUNC_CASES))
    return results


ALL_CASES = {**CASES, **FLIP_CASES, **TRUNC_CASES}


@pytest.mark.parametrize("name", list(ALL_CASES))
def test_termination_cause_flags_and_reward(case_results, name):
    _, cause, terminated, truncated, reward = ALL_CASES[name]
    r = case_results[name]
    info = r["info"]
    assert CAUSES[int(info["cause"])] == cause
    assert bool(r["terminated"]) is bool(terminated)
    assert bool(r["truncated"]) is bool(truncated)
    failed = cause in ("flipped", "outside", "risk", "stalled")
    assert float(info["r_fail"]) == (-2.0 if failed else 0.0)
    assert bool(info["success"]) is (cause == "success")
    assert float(info["r_success"]) == (10.0 if cause == "success" else 0.0)
    if reward is not None:
        assert float(r["reward"]) == pytest.approx(reward, abs=0.02)
    # The clock advances by k control periods of 32 ms, k in {5, 6, 7}.
    k = int(info["periods"])
    assert 5 <= k <= 7
    assert float(info["dt_step"]) == pytest.approx(0.032 * k)
    assert float(r["state"].time) == pytest.approx(float(r["before"].time) + 0.032 * k, abs=1e-4)
    assert int(r["state"].steps) == 1


def test_consecutive_counters(case_results):
    assert int(case_results["outside_once"]["state"].outside_count) == 1
    assert int(case_results["outside_twice"]["state"].outside_count) == 2
    assert int(case_results["risk_once"]["state"].risk_count) == 1
    assert int(case_results["running"]["state"].outside_count) == 0
    assert int(case_results["running"]["state"].risk_count) == 0


def test_no_movement_time_accumulates_outside_the_goal_zone_only(case_results):
    def still(name):
        return float(case_results[name]["state"].still_time)

    # A hovering vehicle moves < 3 mm: the whole step counts as no movement.
    assert still("running") == pytest.approx(float(case_results["running"]["info"]["dt_step"]))
    # Inside the goal zone it does not count; a moving step keeps (not resets) the total.
    assert still("still_in_goal_zone") == pytest.approx(4.9)
    assert still("moving") == pytest.approx(4.9)
    assert still("stalled") >= 5.0


def test_failure_before_the_time_limit_is_not_a_truncation(case_results):
    r = case_results["outside_at_time_limit"]
    assert r["terminated"] and not r["truncated"]
    assert float(r["state"].time) >= 60.0


def test_action_constraint_acts_within_an_agent_step(batched_step, build):
    """Starting inside at x = 1.12 m and flying out at +0.5 m/s, the forward command is
    zeroed once the vehicle crosses x = 1.15 m mid-step: only a per-period constraint
    can brake it within the step."""
    fields = dict(pos=(1.12, 0.0, 1.0), target=FAR_T, vel=(0.5, 0.0, 0.0))
    action = jnp.zeros((N_CASES, 4)).at[:, 0].set(1.0)
    states = build.stack([build.state(PARAMS, **fields)] * N_CASES)
    keys = jax.random.split(jax.random.key(3), N_CASES)
    vx, pitch_sp = {}, {}
    for on in (True, False):
        params = PARAMS.replace(task=TaskParams(constrain_actions=on))
        sim = batched_step(keys, states, action, params)[1].sim
        vx[on] = np.asarray(sim.body.vel[:, 0])
        pitch_sp[on] = np.asarray(sim.pid.att_sp[:, 1])  # deg, > 0 accelerates forward
    assert np.all(vx[False] > 0.44)
    assert np.all(pitch_sp[False] > -1.0)
    # Constrained: the velocity loop brakes (nose-up setpoint) and the vehicle slows.
    assert np.all(pitch_sp[True] < -5.0)
    assert np.all(vx[True] < vx[False] - 0.02)


# --- auto-reset wrapper ------------------------------------------------------------------


def test_auto_reset_at_constructed_episode_ends(build):
    names = ("terminates", "truncates", "continues")
    fields = (dict(OUT, outside_count=1), dict(CORNER, time=59.9), dict(pos=START, target=FAR_T))
    envs = build.stack([build.state(PARAMS, **f) for f in fields])
    state = wrappers.AutoResetState(envs, jnp.full(3, 5.0), jnp.full(3, 10, jnp.int32))
    keys = jax.random.split(jax.random.key(0), 3)
    step = jax.jit(jax.vmap(wrappers.step, in_axes=(0, 0, 0, None)))
    out = jax.tree.map(np.asarray, step(keys, state, jnp.zeros((3, 4)), PARAMS))
    obs, new, reward, terminated, truncated, info = out
    np.testing.assert_array_equal(terminated, [True, False, False], err_msg=str(names))
    np.testing.assert_array_equal(truncated, [False, True, False])
    np.testing.assert_allclose(info["episode_return"], 5.0 + reward, rtol=1e-6)
    np.testing.assert_array_equal(info["episode_length"], [11, 11, 11])
    # The ended episodes restart hovering at (0, 0, 1) with fresh statistics.
    np.testing.assert_array_equal(new.env.steps, [0, 0, 1])
    np.testing.assert_array_equal(new.episode_length, [0, 0, 11])
    np.testing.assert_allclose(new.episode_return, [0.0, 0.0, 5.0 + reward[2]], rtol=1e-6)
    np.testing.assert_allclose(new.env.time[:2], 0.0)
    np.testing.assert_allclose(new.env.sim.body.pos[:2], [START, START])
    # Returned observation: the new episode's first one (O_base part at the start pose).
    start_base = [0.0] * 8 + [-0.142857, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(obs[:2, :12], [start_base, start_base], atol=1e-5)
    # final_observation: the pre-reset one. x = 1.3 m clips to 1; the corner (0.5, 0.5,
    # 1.5) scales to (0.434783, 0.434783, 0.428571).
    final = info["final_observation"]
    np.testing.assert_allclose(final[0, 6:9], [1.0, 0.0, -0.142857], atol=2e-3)
    np.testing.assert_allclose(final[1, 6:9], [0.434783, 0.434783, 0.428571], atol=2e-3)
    np.testing.assert_allclose(final[2], obs[2])


@pytest.fixture(scope="module")
def random_rollout():
    """1 024 envs x 100 auto-reset steps of uniform random actions in one jitted scan,
    default random reaction time (k in {5, 6, 7})."""
    n, steps = 1024, 100

    def rollout(key):
        key, reset_key = jax.random.split(key)
        _, state = jax.vmap(wrappers.reset, in_axes=(0, None))(
            jax.random.split(reset_key, n), PARAMS
        )

        def body(state, key):
            action_key, step_key = jax.random.split(key)
            action = jax.random.uniform(action_key, (n, 4), minval=-1.0, maxval=1.0)
            keys = jax.random.split(step_key, n)
            obs, state, reward, term, trunc, info = jax.vmap(
                wrappers.step, in_axes=(0, 0, 0, None)
            )(keys, state, action, PARAMS)
            record = dict(
                obs=obs,
                reward=reward,
                done=term | trunc,
                ep_return=info["episode_return"],
                ep_length=info["episode_length"],
                steps=state.env.steps,
                cause=info["cause"],
            )
            return state, record

        return jax.lax.scan(body, state, jax.random.split(key, steps))

    state, record = jax.jit(rollout)(jax.random.key(42))
    return jax.tree.map(np.asarray, state), jax.tree.map(np.asarray, record)


def test_vmapped_random_rollout_is_finite(random_rollout):
    state, record = random_rollout
    assert record["obs"].shape == (100, 1024, 18)
    for leaf in jax.tree.leaves(state) + [record["obs"], record["reward"]]:
        if np.issubdtype(leaf.dtype, np.floating):
            assert np.all(np.isfinite(leaf))
    assert np.all(np.abs(record["obs"]) <= 1.0)
    assert record["done"].sum() > 100  # episodes end and restart within the run


def test_auto_reset_episode_statistics_and_reset_timing(random_rollout):
    _, record = random_rollout
    reward, done = record["reward"], record["done"]
    ret = np.zeros(reward.shape[1])
    length = np.zeros(reward.shape[1], int)
    for t in range(reward.shape[0]):
        ret += reward[t]
        length += 1
        np.testing.assert_allclose(record["ep_return"][t], ret, rtol=1e-4, atol=1e-3)
        np.testing.assert_array_equal(record["ep_length"][t], length)
        # The env restarts exactly where the episode ended, and only there.
        np.testing.assert_array_equal(record["steps"][t] == 0, done[t])
        ret[done[t]] = 0.0
        length[done[t]] = 0
    assert set(np.unique(record["cause"][done])) <= {CAUSE[c] for c in CAUSES[1:]}
    assert np.all(record["cause"][~done] == CAUSE["running"])


# --- gradients and long runs -------------------------------------------------------------


@pytest.mark.slow
def test_grad_of_final_position_wrt_first_action():
    """d(final position)/d(first action) through a 3-step rollout is finite and signed:
    more +vx, +vy, +vz in the first action ends further +x, +y, +z (heading 0)."""

    def final_pos(first_action, key):
        _, state = env.reset_to_target(PARAMS, 4)
        actions = jnp.zeros((3, 4)).at[0].set(first_action)

        def body(state, x):
            return env.step(x[0], state, x[1], PARAMS)[1], None

        state, _ = jax.lax.scan(body, state, (jax.random.split(key, 3), actions))
        return state.sim.body.pos

    jac = np.asarray(jax.jit(jax.jacrev(final_pos))(jnp.full(4, 0.1), jax.random.key(0)))
    assert jac.shape == (3, 4)
    assert np.all(np.isfinite(jac))
    assert jac[0, 0] > 0.01 and jac[1, 1] > 0.01 and jac[2, 2] > 0.01
    off_diagonal = jac[:, :3][~np.eye(3, dtype=bool)]
    assert np.all(np.abs(off_diagonal) < 0.1 * np.diag(jac[:, :3]).min())


@pytest.mark.slow
def test_10k_random_steps_have_no_nan():
    """10 000 auto-reset steps of 128 envs under uniform random actions (1.28 M agent
    steps) in one jitted scan. k is fixed to 5 control periods: the random-k path only
    masks whole periods (its finiteness is covered by the rollout above), while the
    dynamics, PID and reward see the same states, and the run costs 5/7 of k_max.

    What it covers is the horizon: every env lives through 10 000 steps of auto-resets
    (more than 10 episodes each on average, asserted): integrator windup, clocks and
    counters that outlast an episode, reset keys drawn thousands of times. Width is
    covered elsewhere (1 024 envs for 100 steps above; every variant over 1 024 envs),
    so 128 envs instead of 1 024 keep the horizon at 1/8 of the run time (the test is
    run-time bound: ~200 s at 1 024 envs)."""
    n, steps = 128, 10_000
    params = PARAMS.replace(k_min=5, k_max=5)

    def run(key):
        key, reset_key = jax.random.split(key)
        _, state = jax.vmap(wrappers.reset, in_axes=(0, None))(
            jax.random.split(reset_key, n), params
        )

        def body(carry, key):
            state, finite, episodes = carry
            action_key, step_key = jax.random.split(key)
            action = jax.random.uniform(action_key, (n, 4), minval=-1.0, maxval=1.0)
            obs, state, reward, term, trunc, _ = jax.vmap(wrappers.step, in_axes=(0, 0, 0, None))(
                jax.random.split(step_key, n), state, action, params
            )
            finite &= jnp.all(jnp.isfinite(obs)) & jnp.all(jnp.isfinite(reward))
            return (state, finite, episodes + jnp.sum(term | trunc)), None

        carry = (state, jnp.bool_(True), jnp.int32(0))
        return jax.lax.scan(body, carry, jax.random.split(key, steps))[0]

    state, finite, episodes = jax.jit(run)(jax.random.key(2024))
    assert bool(finite)
    floats = [x for x in jax.tree.leaves(state) if jnp.issubdtype(x.dtype, jnp.floating)]
    assert all(bool(jnp.all(jnp.isfinite(x))) for x in floats)
    assert int(episodes) > 10 * n  # many episodes of every env ended and restarted


# --- parameter validation ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("build_params", "field"),
    [
        (lambda: EnvParams(dt=-0.002), "dt"),
        (lambda: EnvParams(dt=0.0), "dt"),
        (lambda: EnvParams(dt=float("nan")), "dt"),
        (lambda: EnvParams(task=TaskParams(targets=np.zeros((0, 3)))), "targets"),
        (lambda: TaskParams(targets=np.zeros((5, 2))), "targets"),
        (lambda: EnvParams(k_min=0), "k_min"),
        (lambda: EnvParams(k_min=0, k_max=0), "k_min"),
        (lambda: EnvParams(k_max=4), "k_max"),
        (lambda: EnvParams(k_min=6, k_max=5), "k_max"),
        (lambda: EnvParams(k_min=2.5), "k_min"),
        (lambda: EnvParams(substeps=0), "substeps"),
        (lambda: EnvParams(backend="bullet"), "backend"),
        (lambda: EnvParams(observation="rgb"), "observation"),
        (lambda: EnvParams(action_type="multi_discrete"), "action_type"),
        (lambda: VehicleParams(mass=0.0), "mass"),
        (lambda: VehicleParams(mass=-0.027), "mass"),
        (lambda: VehicleParams(inertia=(1.6e-5, -1.6e-5, 2.9e-5)), "inertia"),
        (lambda: VehicleParams(motor_tau=0.0), "motor_tau"),
        (lambda: TaskParams(area_low=(0.0, 0.0, 0.0), area_high=(0.0, 1.0, 1.0)), "area"),
        (lambda: TaskParams(episode_time=0.0), "episode_time"),
        (lambda: TaskParams(max_outside_steps=0), "max_outside_steps"),
        (lambda: env.make(task={"targets": np.zeros((0, 3))}), "targets"),
    ],
)
def test_bad_params_raise_a_clear_value_error(build_params, field):
    with pytest.raises(ValueError, match=field) as err:
        build_params()
    assert "\n" not in str(err.value)


def test_valid_params_survive_tree_operations():
    params = env.make(task={"episode_time": 30.0}, k_min=6, observation="tc")
    doubled = jax.tree.map(lambda x: x * 2 if isinstance(x, float) else x, params)
    assert doubled.task.episode_time == 60.0
    assert jax.jit(lambda p: p.task.episode_time * 2)(params) == 60.0
