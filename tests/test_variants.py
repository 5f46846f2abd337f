"""Task variants (``jaxogn.task.variants``): wind through the drag model, moving
targets, obstacles with the Multi-ranger deck, domain randomisation, against
hand-computed values and invariants; jit/vmap/grad safety; the paper task unchanged
when a variant's ranges have zero width."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn import env
from jaxogn.config import TASK_PRESETS, ConfigError, make_config, task_preset, with_variants
from jaxogn.env import CAUSE, EnvParams
from jaxogn.envs import wrappers
from jaxogn.sim.dynamics import analytic_step, hovering_body, quat_to_euler
from jaxogn.sim.vehicle import VehicleParams
from jaxogn.task.params import TaskParams, make_task
from jaxogn.task.variants import (
    ObstacleParams,
    RandomisationParams,
    TargetMotionParams,
    WindParams,
    bounce,
    collides,
    ranger_distances,
)

VEHICLE = VehicleParams()
M, G = 0.027, 9.81
CX, CZ = 0.0147, 0.0128  # drag magnitudes, N/(m/s)


def variant_params(name: str, **env_fields) -> EnvParams:
    return EnvParams(task=make_task(TASK_PRESETS[name]), **env_fields)


# --- wind --------------------------------------------------------------------------------


def test_level_body_in_wind_accelerates_to_the_wind_speed_as_first_order_drag():
    # Thrust balances gravity; the only horizontal force is c (w - v): v = w (1 - e^{-ct/m}).
    wind = jnp.array([1.0, 0.0, 0.0])
    thrust = jnp.full(4, M * G / 4)
    dt, steps = 0.002, 500

    def body(_, b):
        return analytic_step(VEHICLE, b, thrust, dt, wind)

    final = jax.jit(lambda b: jax.lax.fori_loop(0, steps, body, b))(hovering_body([0, 0, 1]))
    expected = 1.0 - np.exp(-CX * dt * steps / M)  # 0.4199 m/s after 1 s
    np.testing.assert_allclose(final.vel[0], expected, rtol=2e-3)
    np.testing.assert_allclose(final.vel[1:], 0.0, atol=1e-5)


def test_hover_in_constant_wind_tilts_into_it_to_the_drag_balance():
    # Zero velocity command, 1 m/s wind along +x: the PID's integrator brings the
    # ground speed to zero, so air velocity = -w. With pitch theta (Ry), thrust T along
    # (sin, 0, cos) and the body-frame drag: T sin + w (cx cos^2 + cz sin^2) = 0 and
    # T cos - w (cx - cz) sin cos = m g. Solved by fixed-point iteration below.
    w = 1.0
    theta = 0.0
    for _ in range(50):
        s, c = np.sin(theta), np.cos(theta)
        thrust = (M * G + w * (CX - CZ) * s * c) / c
        theta = np.arcsin(-w * (CX * c * c + CZ * s * s) / thrust)
    assert -0.0562 < theta < -0.0550  # about -3.18 deg: nose up, into the wind
    params = EnvParams()
    sim = env.initial_sim(params)
    periods = 4000  # 128 s: the velocity loop's integrator settles (time constant ~25 s)

    run = jax.jit(
        lambda s: jax.lax.fori_loop(
            0, periods, lambda _, x: env.control_period(params, x, jnp.zeros(4), wind), s
        )
    )
    wind = jnp.array([w, 0.0, 0.0])
    final = run(sim)
    roll, pitch, _ = np.asarray(quat_to_euler(final.body.quat))
    np.testing.assert_allclose(pitch, theta, rtol=0.02)
    assert abs(roll) < 1e-3
    assert np.linalg.norm(final.body.vel) < 5e-3


def test_gusts_are_a_stationary_gauss_markov_process():
    task = make_task({"wind": {"speed": [0.0, 0.0], "gust_std": 0.3, "gust_tau": 0.5}})
    params = EnvParams(task=task)
    n = 4096
    _, states = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(jax.random.key(0), n), params
    )
    np.testing.assert_allclose(np.std(np.asarray(states.variant.gust), axis=0), 0.3, rtol=0.05)
    np.testing.assert_allclose(states.variant.wind, 0.0, atol=1e-7)
    step = jax.vmap(env.step, in_axes=(0, 0, None, None))
    _, new, *_, info = step(jax.random.split(jax.random.key(1), n), states, jnp.zeros(4), params)
    g0, g1 = np.asarray(states.variant.gust), np.asarray(new.variant.gust)
    a = np.exp(-np.asarray(info["dt_step"]) / 0.5)[:, None]
    np.testing.assert_allclose(np.std(g1, axis=0), 0.3, rtol=0.05)
    # The innovation g1 - a g0 is independent of g0 with std sigma sqrt(1 - a^2).
    innovation = (g1 - a * g0) / np.sqrt(1 - a**2)
    np.testing.assert_allclose(np.std(innovation), 0.3, rtol=0.05)
    assert abs(np.corrcoef(innovation[:, 0], g0[:, 0])[0, 1]) < 0.05


def test_wind_speed_and_direction_are_drawn_in_range_per_episode():
    params = EnvParams(task=make_task({"wind": {"speed": [0.2, 0.5], "gust_std": 0.0}}))
    keys = jax.random.split(jax.random.key(3), 512)
    _, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    wind = np.asarray(states.variant.wind)
    speed = np.linalg.norm(wind, axis=1)
    assert speed.min() >= 0.2 - 1e-6 and speed.max() <= 0.5 + 1e-6
    assert np.all(wind[:, 2] == 0.0)
    angles = np.arctan2(wind[:, 1], wind[:, 0])
    assert np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0].min() > 90  # ~128 each


# --- moving targets ----------------------------------------------------------------------


def test_bounce_reflects_off_the_box_walls():
    motion = TargetMotionParams(low=(-0.95, -0.95), high=(0.95, 0.95))
    pos, vel = bounce(motion, jnp.array([0.9, 0.0, 1.0]), jnp.array([0.1, -0.05, 0.0]), 1.0)
    np.testing.assert_allclose(pos, [0.9, -0.05, 1.0], atol=1e-6)  # 1.0 reflects to 0.9
    np.testing.assert_allclose(vel, [-0.1, -0.05, 0.0], atol=1e-7)
    pos, vel = bounce(motion, jnp.array([-0.9, -0.92, 0.5]), jnp.array([-0.1, -0.1, 0.0]), 0.5)
    np.testing.assert_allclose(pos, [-0.95, -0.93, 0.5], atol=1e-6)  # -0.97 -> -0.93
    np.testing.assert_allclose(vel, [-0.1, 0.1, 0.0], atol=1e-7)


def _closeness_sensors(pos, yaw, target, lam=0.5):
    """The documented TS sensors, re-derived: c max(0, b . u) in the level frame."""
    s = np.sqrt(0.5)
    bores = np.array([[-1, 0, 0], [0, 1, 0], [0, -1, 0], [s, 0, s], [1, 0, 0], [s, 0, -s]])
    d = np.asarray(target, float) - np.asarray(pos, float)
    c, sn = np.cos(yaw), np.sin(yaw)
    level = np.array([c * d[0] + sn * d[1], -sn * d[0] + c * d[1], d[2]])
    dist = np.linalg.norm(level)
    return 2 * lam / (lam + dist) * np.maximum(0.0, bores @ (level / dist)) - 1


def test_moving_target_path_and_the_sensors_follow_it():
    params = variant_params("moving-target")
    _, state = env.reset_to_target(params, 4, jax.random.key(0))  # start (0.95, 0, 0.5)
    velocity = jnp.array([-0.1, 0.05, 0.0])
    state = state.replace(variant=state.variant.replace(target_velocity=velocity))
    step = jax.jit(env.step, static_argnums=())
    time = 0.0
    for i in range(6):
        obs, state, _, _, _, info = step(jax.random.key(i), state, jnp.zeros(4), params)
        time += float(info["dt_step"])
        expected = np.array([0.95 - 0.1 * time, 0.05 * time, 0.5])
        np.testing.assert_allclose(info["target"], expected, atol=1e-5)
        pos = np.asarray(info["position"])
        np.testing.assert_allclose(info["distance"], np.linalg.norm(expected - pos), atol=1e-5)
        sensors = _closeness_sensors(pos, float(info["yaw"]), expected)
        np.testing.assert_allclose(obs[12:], np.clip(sensors, -1, 1), atol=1e-5)


def test_moving_target_speed_is_drawn_in_range_and_the_24_start_poses_are_kept():
    params = variant_params("moving-target")
    index = jnp.arange(24)
    keys = jax.random.split(jax.random.key(5), 24)
    _, states = jax.vmap(env.reset_to_target, in_axes=(None, 0, 0))(params, index, keys)
    np.testing.assert_allclose(states.target, TaskParams().targets)
    speed = np.linalg.norm(np.asarray(states.variant.target_velocity), axis=1)
    assert speed.min() >= 0.05 - 1e-6 and speed.max() <= 0.15 + 1e-6


# --- obstacles and the ranger deck ------------------------------------------------------


OBSTACLE_TASK = make_task({"obstacles": {}})


def ranges(obstacles, pos, yaw, task=OBSTACLE_TASK):
    return np.asarray(ranger_distances(task, jnp.asarray(obstacles, jnp.float32), pos, yaw))


@pytest.mark.parametrize(
    "obstacles, pos, yaw, expected",
    [
        # Cylinder 0.5 m ahead, r 0.1: front 0.4; walls at +-1.15 m; ceiling at 2 m.
        ([[0.5, 0.0, 0.1]], [0.0, 0.0, 1.0], 0.0, [0.4, 1.15, 1.15, 1.15, 1.0]),
        # Turned left 90 deg: the cylinder is on the right.
        ([[0.5, 0.0, 0.1]], [0.0, 0.0, 1.0], np.pi / 2, [1.15, 1.15, 1.15, 0.4, 1.0]),
        # Off-axis by 0.06 m: 0.5 - sqrt(0.1^2 - 0.06^2) = 0.42.
        ([[0.5, 0.06, 0.1]], [0.0, 0.0, 1.0], 0.0, [0.42, 1.15, 1.15, 1.15, 1.0]),
        # Missed by the ray (offset > r), behind the vehicle, and a cylinder on the left.
        (
            [[0.5, 0.2, 0.1], [-0.3, 0.0, 0.05], [0.0, 0.8, 0.2]],
            [0.0, 0.0, 0.5],
            0.0,
            [1.15, 0.25, 0.6, 1.15, 1.5],
        ),
        # Diagonal heading from (0.15, -0.15): the nearer wall along each ray is 1.0 m
        # (1.41421 m along the ray) or 1.3 m (1.83848 m) away; ceiling 0.1 m above.
        (
            [[5.0, 5.0, 0.1]],
            [0.15, -0.15, 1.9],
            np.pi / 4,
            [1.41421, 1.41421, 1.83848, 1.41421, 0.1],
        ),
        # Inside a cylinder: the horizontal rays read 0.
        ([[0.0, 0.0, 0.1]], [0.05, 0.0, 1.0], 0.3, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ],
)
def test_ranger_distances_on_constructed_scenes(obstacles, pos, yaw, expected):
    np.testing.assert_allclose(ranges(obstacles, jnp.asarray(pos), yaw), expected, atol=1e-5)


def test_ranger_readings_are_capped_at_the_deck_range():
    task = make_task({"obstacles": {}, "area_low": [-10, -10, 0.25], "area_high": [10, 10, 20]})
    out = ranges([[100.0, 0.0, 0.1]], jnp.array([0.0, 3.0, 1.0]), 0.0, task)
    np.testing.assert_allclose(out, [4.0, 4.0, 4.0, 4.0, 4.0])
    params = EnvParams(task=task)
    _, state = env.reset_to_target(params, 0, jax.random.key(0))
    state = state.replace(variant=state.variant.replace(obstacles=jnp.array([[100.0, 0, 0.1]])))
    obs = env.observation(params, state)
    assert obs.shape == (params.obs_dim,) == (23,)
    np.testing.assert_allclose(obs[18:], 1.0)  # 2 * 4 / 4 - 1


def test_collision_terminates_with_the_failure_penalty():
    params = variant_params("obstacles")
    _, state = env.reset_to_target(params, 0, jax.random.key(0))
    far = jnp.array([[5.0, 5.0, 0.1], [6.0, 5.0, 0.1], [7.0, 5.0, 0.1]])
    # A cylinder 0.1 m beside the start (surface 0.05 m away < vehicle radius 0.07 m).
    near = far.at[0].set(jnp.array([0.1, 0.0, 0.05]))
    step = jax.jit(env.step)
    for obstacles, hit in ((far, False), (near, True)):
        s = state.replace(variant=state.variant.replace(obstacles=obstacles))
        _, _, reward, terminated, truncated, info = step(jax.random.key(1), s, jnp.zeros(4), params)
        assert bool(terminated) is hit and not bool(truncated)
        assert int(info["cause"]) == (CAUSE["collision"] if hit else CAUSE["running"])
        np.testing.assert_allclose(info["r_fail"], -2.0 if hit else 0.0)
        no_fail = info["r_vel"] + 0.1 * info["r_pose"] + info["r_penalty"]
        np.testing.assert_allclose(reward, no_fail + info["r_fail"], atol=1e-6)


def test_collides_at_the_vehicle_radius():
    obstacles = jnp.array([[0.0, 0.0, 0.1]])
    assert bool(collides(OBSTACLE_TASK, obstacles, jnp.array([0.169, 0.0, 1.0])))
    assert not bool(collides(OBSTACLE_TASK, obstacles, jnp.array([0.171, 0.0, 1.0])))


def test_obstacles_keep_clear_of_start_and_target_and_stay_in_the_area():
    params = variant_params("obstacles")
    n = 512
    index = jnp.arange(n) % 24
    keys = jax.random.split(jax.random.key(2), n)
    _, states = jax.vmap(env.reset_to_target, in_axes=(None, 0, 0))(params, index, keys)
    ob = np.asarray(states.variant.obstacles)  # (n, 3, 3)
    placed = ob[..., 0] < 100
    assert placed.mean() > 0.95
    r = ob[..., 2]
    assert r.min() >= 0.05 - 1e-6 and r.max() <= 0.15 + 1e-6
    xy = ob[..., :2]
    target = np.asarray(states.target)[:, None, :2]
    for point in (np.zeros((1, 1, 2)), target):
        gap = np.linalg.norm(xy - point, axis=-1) - r
        assert np.all(gap[placed] > 0.3)
    inside = (np.abs(xy) + r[..., None] <= 1.15 + 1e-6).all(-1)
    assert np.all(inside[placed])
    assert len(np.unique(xy[:, 0, 0])) == n  # differ per episode


# --- domain randomisation ----------------------------------------------------------------


def test_randomised_params_stay_in_range_and_differ_per_env():
    params = variant_params("randomised")
    n = 256
    _, states = jax.vmap(env.reset, in_axes=(0, None))(
        jax.random.split(jax.random.key(0), n), params
    )
    v = states.variant.vehicle
    assert len(jax.tree.leaves(v)) == 4  # the state holds the draws, not the whole vehicle
    for name, (lo, hi) in (
        ("mass", (0.9, 1.1)),
        ("thrust_max", (0.9, 1.1)),
        ("motor_tau", (0.75, 1.5)),
    ):
        scale = np.asarray(getattr(v, name)) / getattr(VEHICLE, name)
        assert scale.min() >= lo - 1e-6 and scale.max() <= hi + 1e-6
        assert len(np.unique(scale)) == n
    drag = np.asarray(v.drag) / np.asarray(VEHICLE.drag)
    assert drag.min() >= 0.5 - 1e-6 and drag.max() <= 1.5 + 1e-6
    np.testing.assert_allclose(drag, drag[:, :1] * np.ones(3), rtol=1e-6)  # one factor
    noise = np.asarray(states.variant.noise_std)
    assert noise.min() >= 0.0 and noise.max() <= 0.02
    assert set(np.unique(states.variant.latency)) == {0, 1, 2}
    # The hover motors start at the episode's weight.
    np.testing.assert_allclose(states.sim.motor[:, 0], np.asarray(v.mass) * 9.81 / 4, rtol=1e-6)


ZERO_WIDTH = {
    "mass": [1.0, 1.0],
    "thrust": [1.0, 1.0],
    "motor_tau": [1.0, 1.0],
    "drag": [1.0, 1.0],
    "sensor_noise": [0.0, 0.0],
    "latency": [0, 0],
}


def _rollout(params, steps=8, n=4):
    """(obs, reward, position) of ``steps`` auto-reset steps of ``n`` envs under random
    actions."""
    actions = jax.random.uniform(jax.random.key(9), (steps, n, 4), minval=-1, maxval=1)

    def run(key):
        obs, state = jax.vmap(wrappers.reset, in_axes=(0, None))(jax.random.split(key, n), params)

        def body(carry, xs):
            state, _ = carry
            key, action = xs
            keys = jax.random.split(key, n)
            obs, state, reward, *_ = jax.vmap(wrappers.step, in_axes=(0, 0, 0, None))(
                keys, state, action, params
            )
            return (state, obs), (obs, reward, state.env.sim.body.pos)

        keys = jax.random.split(jax.random.key(1), steps)
        return jax.lax.scan(body, (state, obs), (keys, actions))[1]

    return jax.jit(run)(jax.random.key(0))


def test_zero_width_randomisation_reproduces_the_paper_task():
    zero_width = EnvParams(task=make_task({"randomisation": ZERO_WIDTH}))
    keys = jax.random.split(jax.random.key(0), 64)
    obs_p, paper = jax.vmap(env.reset, in_axes=(0, None))(keys, EnvParams())
    obs_z, zero = jax.vmap(env.reset, in_axes=(0, None))(keys, zero_width)
    # The episode draws are the nominal values exactly, and so is the first episode.
    for name in ("mass", "thrust_max", "motor_tau", "drag"):
        got = np.asarray(getattr(zero.variant.vehicle, name))
        nominal = np.asarray(getattr(VEHICLE, name), np.float32)  # the program's float32 constants
        np.testing.assert_array_equal(got, np.broadcast_to(nominal, got.shape))
    np.testing.assert_array_equal(zero.variant.noise_std, 0.0)
    np.testing.assert_array_equal(zero.variant.latency, 0)
    np.testing.assert_array_equal(obs_p, obs_z)
    np.testing.assert_array_equal(paper.target, zero.target)
    # Rollouts: the paper's vehicle is one constant, the episode's a per-env value, so
    # XLA vectorises the two programs differently (FMA contraction) and float32
    # round-off differs by an ulp per physics step (as between the Pallas and JAX
    # rollouts), amplified by the stiff rate loop.
    paper = _rollout(EnvParams())
    for name, params in (
        ("randomisation", zero_width),
        ("wind", EnvParams(task=make_task({"wind": {"speed": [0, 0], "gust_std": 0.0}}))),
    ):
        for a, b in zip(paper, _rollout(params), strict=True):
            np.testing.assert_allclose(a, b, atol=2e-5, err_msg=name)


def test_latency_holds_the_previous_command_for_the_first_periods():
    task = make_task({"randomisation": {**ZERO_WIDTH, "latency": [2, 2]}})
    params = EnvParams(task=task, k_min=5, k_max=5)
    _, state = env.reset_to_target(params, 0, jax.random.key(0))
    up = jnp.array([0.0, 0.0, 1.0, 0.0])  # +0.5 m/s climb
    _, s1, *_ = jax.jit(env.step)(jax.random.key(1), state, up, params)
    # The climb starts after 2 of the 5 periods: 2 periods of hover, then 3 of climb.
    command = up * 0.5
    hover = env.hold_action(EnvParams(k_min=2, k_max=2), state.sim, jnp.zeros(4), 2)
    late = env.hold_action(EnvParams(k_min=3, k_max=3), hover, command, 3)
    direct = env.hold_action(EnvParams(k_min=5, k_max=5), state.sim, command, 5)
    np.testing.assert_allclose(s1.sim.body.pos, late.body.pos, atol=1e-6)
    assert float(s1.sim.body.pos[2]) < float(direct.body.pos[2]) - 1e-4
    np.testing.assert_allclose(s1.variant.command, command)


def test_sensor_noise_has_the_drawn_std():
    task = make_task({"randomisation": {**ZERO_WIDTH, "sensor_noise": [0.01, 0.01]}})
    params = EnvParams(task=task, observation="base")
    n = 2048
    keys = jax.random.split(jax.random.key(4), n)
    noisy, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    clean, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, EnvParams(observation="base"))
    # Unclipped components (|x| < 0.9): the difference is N(0, 0.01^2).
    diff = np.asarray(noisy - clean)[:, :9]
    np.testing.assert_allclose(np.std(diff), 0.01, rtol=0.05)
    assert abs(np.mean(diff)) < 1e-3


# --- every variant: jit, vmap, grad ------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in TASK_PRESETS if n != "paper"])
def test_every_variant_vmaps_over_1024_envs_nan_free(name):
    params = variant_params(name)
    obs, reward, pos = _rollout(params, steps=10, n=1024)
    assert obs.shape == (10, 1024, params.obs_dim)
    for x in (obs, reward, pos):
        assert np.all(np.isfinite(np.asarray(x)))


@pytest.mark.parametrize("name", ["wind", "randomised"])
def test_grad_passes_through_the_dynamics_of_the_physics_variants(name):
    params = variant_params(name)
    _, state = env.reset_to_target(params, 4, jax.random.key(0))

    def final_x(action):
        _, new, *_ = env.step(jax.random.key(1), state, action, params)
        return new.sim.body.pos[0]

    g = jax.grad(final_x)(jnp.zeros(4))
    assert np.all(np.isfinite(g)) and g[0] > 0  # more forward command, further forward


def test_grad_wrt_the_wind_speed_pushes_downwind():
    params = EnvParams()
    sim = env.initial_sim(params)

    def drift(w):
        wind = jnp.stack([w, 0.0, 0.0])
        return env.hold_action(params, sim, jnp.zeros(4), 5, wind=wind).body.pos[0]

    assert float(jax.grad(drift)(0.5)) > 0


def test_variant_params_vmap_per_env():
    # The wind speed range as a per-env leaf: each env draws inside its own range.
    params = EnvParams(task=make_task({"wind": {"gust_std": 0.0}}))

    def reset(key, speed):
        wind = params.task.wind.replace(speed=(speed, speed))
        return env.reset(key, params.replace(task=params.task.replace(wind=wind)))

    speeds = jnp.array([0.1, 0.3, 0.6])
    _, states = jax.vmap(reset)(jax.random.split(jax.random.key(0), 3), speeds)
    np.testing.assert_allclose(np.linalg.norm(states.variant.wind, axis=1), speeds, rtol=1e-5)


# --- validation --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: WindParams(speed=(0.5, 0.2)), "WindParams.speed"),
        (lambda: WindParams(gust_tau=0.0), "WindParams.gust_tau"),
        (lambda: TargetMotionParams(speed=(-0.1, 0.1)), "TargetMotionParams.speed"),
        (lambda: ObstacleParams(count=0), "ObstacleParams.count"),
        (lambda: ObstacleParams(radius=(0.0, 0.1)), "ObstacleParams.radius"),
        (lambda: RandomisationParams(mass=(1.2, 1.1)), "RandomisationParams.mass"),
        (lambda: RandomisationParams(latency=(0, 1.5)), "RandomisationParams.latency"),
        (lambda: EnvParams(task=make_task({"randomisation": {"latency": [0, 5]}})), "k_min"),
    ],
)
def test_invalid_variant_params_raise_a_clear_value_error(build, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        build()


def test_config_task_presets_and_one_line_errors():
    assert task_preset("wind") == {"wind": {}}
    assert make_config("td3", "none", "smoke", task=task_preset("obstacles")).task
    with pytest.raises(ConfigError, match="unknown task 'gale'; choose one of paper, wind"):
        task_preset("gale")
    with pytest.raises(ConfigError) as e:
        make_config("td3", "none", "smoke", task={"wind": {"speed": [1.0, 0.5]}})
    assert "\n" not in str(e.value) and "WindParams.speed" in str(e.value)
    with pytest.raises(ConfigError, match="unknown wind field"):
        make_config("td3", "none", "smoke", task={"wind": {"sped": [0, 1]}})


def test_with_variants_swaps_the_variant_fields_and_keeps_the_protocol():
    targets = [[0.6, 0.0, 1.0]]
    run_task = {"targets": targets, "episode_time": 3.0, "wind": {"speed": [0.2, 0.3]}}
    swapped = with_variants(run_task, {"target_motion": {}})
    assert swapped == {"targets": targets, "episode_time": 3.0, "target_motion": {}}
    assert with_variants(run_task, {}) == {"targets": targets, "episode_time": 3.0}
    swapped["targets"][0][0] = 9.0  # a fresh dict: the run's config is untouched
    assert run_task["targets"] == [[0.6, 0.0, 1.0]] and "wind" in run_task


@pytest.mark.slow
@pytest.mark.parametrize("name", ["wind", "moving-target"])
def test_the_scripted_expert_still_solves_the_moderate_variants(name):
    from benchmarks.expert_variants import expert_outcomes

    cause, end_time = expert_outcomes(variant_params(name), trials=1, seconds=30.0)
    assert np.mean(cause == CAUSE["success"]) >= 0.95
