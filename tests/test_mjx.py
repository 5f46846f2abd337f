"""The MJX backend describes the same vehicle as the analytic one and flies the same.

Expectations are independent of the MJX code: the vehicle table of the spec, the
Newton-Euler equations of ``dynamics.accelerations``, a closed-form fall with linear
drag, and the analytic backend for the closed-loop comparison.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxogn import env
from jaxogn.sim.dynamics import (
    RigidBody,
    accelerations,
    analytic_step,
    drag_force,
    euler_to_quat,
    quat_to_euler,
)
from jaxogn.sim.mjx_backend import crazyflie_mjcf, mjx, mjx_step, shipped_mjcf, vehicle_model
from jaxogn.sim.vehicle import VehicleParams

DT = 0.002
LEVER = 0.046 / np.sqrt(2.0)
YAW = 0.005964552


def test_shipped_model_is_the_default_vehicle():
    assert shipped_mjcf() == crazyflie_mjcf(VehicleParams())
    model = mujoco.MjModel.from_xml_string(shipped_mjcf())
    assert model.nbody == 2 and model.nu == 4 and model.nq == 7 and model.nv == 6
    np.testing.assert_allclose(model.body_mass[1], 0.027, rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[1], [1.6572e-5, 1.6656e-5, 2.9262e-5], rtol=1e-12)
    np.testing.assert_allclose(model.body_ipos[1], 0.0, atol=0)
    np.testing.assert_allclose(model.body_iquat[1], [1, 0, 0, 0], atol=0)
    # M1 front-right, M2 rear-right, M3 rear-left, M4 front-left; CW motors M1, M3
    # push the body counter-clockwise (+z torque).
    signs = np.array([[1, -1], [-1, -1], [-1, 1], [1, 1]])
    np.testing.assert_allclose(model.site_pos[:, :2], signs * LEVER, rtol=1e-7)
    np.testing.assert_allclose(model.site_pos[:, 2], 0.0, atol=0)
    gear = np.zeros((4, 6))
    gear[:, 2] = 1.0
    gear[:, 5] = np.array([1, -1, 1, -1]) * YAW
    np.testing.assert_allclose(model.actuator_gear, gear, rtol=1e-9)
    assert model.opt.timestep == DT and model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_mjcf_follows_params_and_rejects_tracers():
    params = VehicleParams(mass=0.031, inertia=(2e-5, 2.1e-5, 3.5e-5), arm=0.05, yaw_coeff=0.007)
    model = mujoco.MjModel.from_xml_string(crazyflie_mjcf(params))
    np.testing.assert_allclose(model.body_mass[1], 0.031, rtol=1e-12)
    np.testing.assert_allclose(model.body_inertia[1], [2e-5, 2.1e-5, 3.5e-5], rtol=1e-12)
    np.testing.assert_allclose(np.abs(model.site_pos[:, :2]), 0.05 / np.sqrt(2.0), rtol=1e-7)
    np.testing.assert_allclose(model.actuator_gear[:, 5], [0.007, -0.007, 0.007, -0.007])
    with pytest.raises(ValueError, match="concrete VehicleParams.mass"):
        jax.jit(lambda m: crazyflie_mjcf(VehicleParams(mass=m)))(0.03)


def test_params_written_into_the_template_equal_a_model_compiled_from_them():
    """MuJoCo's compiler is the reference for the fields ``vehicle_model`` writes, and a
    step of the compiled model equals ``mjx_step`` (no other derived field matters)."""
    params = VehicleParams(mass=0.033, inertia=(2e-5, 1.8e-5, 3.1e-5), arm=0.06, gravity=9.7)
    compiled = mjx.put_model(mujoco.MjModel.from_xml_string(crazyflie_mjcf(params, dt=0.004)))
    written = vehicle_model(params, 0.004)
    for field in ("body_mass", "body_subtreemass", "body_inertia", "site_pos", "actuator_gear"):
        np.testing.assert_allclose(getattr(written, field), getattr(compiled, field), rtol=1e-6)
    np.testing.assert_allclose(written.opt.gravity, compiled.opt.gravity, rtol=1e-7)
    np.testing.assert_allclose(written.opt.timestep, compiled.opt.timestep, rtol=1e-7)
    body = RigidBody(
        jnp.array([0.1, 0.2, 1.0]),
        euler_to_quat(0.2, -0.1, 0.5),
        jnp.array([0.4, -0.2, 0.1]),
        jnp.array([1.0, -2.0, 0.5]),
    )
    thrust = jnp.array([0.04, 0.09, 0.05, 0.08])
    ours = jax.jit(mjx_step)(params, body, thrust, 0.004)

    @jax.jit
    def reference(body):
        data = mjx.make_data(compiled).replace(
            qpos=jnp.concatenate([body.pos, body.quat]),
            qvel=jnp.concatenate([body.vel, body.omega]),
            ctrl=thrust,
        )
        drag = drag_force(params, body.quat, body.vel)
        data = mjx.step(compiled, data.replace(xfrc_applied=data.xfrc_applied.at[1, :3].set(drag)))
        return data.qpos, data.qvel

    qpos, qvel = reference(body)
    np.testing.assert_allclose(jnp.concatenate([ours.pos, ours.quat]), qpos, atol=1e-7)
    np.testing.assert_allclose(jnp.concatenate([ours.vel, ours.omega]), qvel, atol=1e-6)


def _stack(items):
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x, jnp.float32) for x in xs]), *items)


@pytest.fixture(scope="module")
def batch_step():
    """jit(vmap) of one physics step of either backend over (params, body, thrust)."""
    batched = {
        name: jax.jit(jax.vmap(fn, in_axes=(0, 0, 0, None)))
        for name, fn in (("mjx", mjx_step), ("analytic", analytic_step))
    }
    return lambda name, *args: batched[name](*args, DT)


def test_single_step_accelerations_match_newton_euler(batch_step):
    """Tilted, spinning, moving bodies under uneven thrust, with each vehicle param
    changed in turn (so every field the step writes into the MJX model is used)."""
    params = [
        VehicleParams(),
        VehicleParams(mass=0.04),
        VehicleParams(inertia=(3e-5, 1.2e-5, 5e-5)),
        VehicleParams(arm=0.07, yaw_coeff=0.012),
        VehicleParams(gravity=3.7, drag=(-0.03, -0.01, -0.02)),
    ]
    bodies = [
        RigidBody(
            pos=jnp.array([0.1 * i, -0.2, 1.0]),
            quat=euler_to_quat(0.3 - 0.1 * i, -0.25 + 0.05 * i, 1.0 + 0.7 * i),
            vel=jnp.array([0.5, -0.3 + 0.1 * i, 0.2]),
            omega=jnp.array([2.0, -1.5, 3.0 - i]),
        )
        for i in range(len(params))
    ]
    thrust = jnp.array([[0.05, 0.07, 0.06, 0.09]] * len(params)) * jnp.arange(1, 6)[:, None] / 3
    p, b = _stack(params), _stack(bodies)
    out = batch_step("mjx", p, b, thrust)
    lin, ang = jax.vmap(accelerations)(p, b, thrust)
    np.testing.assert_allclose((out.vel - b.vel) / DT, lin, rtol=1e-4, atol=3e-4)
    np.testing.assert_allclose((out.omega - b.omega) / DT, ang, rtol=1e-4, atol=2e-3)
    ref = batch_step("analytic", p, b, thrust)
    np.testing.assert_allclose(out.pos, ref.pos, atol=1e-6)
    np.testing.assert_allclose(out.quat, ref.quat, atol=1e-6)
    assert np.abs(np.asarray(ang)).min() > 1.0  # rates far above the tolerance


def test_each_motor_wrench_is_the_motor_geometry(batch_step):
    """Level bodies at rest with one motor at 0.05 N (M1..M4), and all four: each motor
    lifts its corner (roll torque y f, pitch torque -x f) and spins the body by
    +/- yaw_coeff f (CW M1, M3 counter-clockwise), over the inertia; the same batch
    size as above, so the compiled step is reused."""
    vp = VehicleParams()
    body = RigidBody(jnp.array([0.0, 0, 1]), jnp.array([1.0, 0, 0, 0]), jnp.zeros(3), jnp.zeros(3))
    f = 0.05
    thrust = np.zeros((5, 4), np.float32)
    thrust[np.arange(4), np.arange(4)] = f
    thrust[4] = f
    out = batch_step("mjx", _stack([vp] * 5), _stack([body] * 5), jnp.asarray(thrust))
    x, y = np.array([1, -1, -1, 1]) * LEVER, np.array([-1, -1, 1, 1]) * LEVER
    spin = np.array([1, -1, 1, -1])
    torque = np.stack([y * f, -x * f, spin * YAW * f], axis=1)
    torque = np.concatenate([torque, torque.sum(0, keepdims=True)])
    np.testing.assert_allclose(out.omega / DT, torque / np.array(vp.inertia), rtol=1e-4, atol=1e-3)
    lift = thrust.sum(1) / 0.027 - 9.81
    np.testing.assert_allclose(out.vel[:, :2], 0.0, atol=1e-9)
    np.testing.assert_allclose(out.vel[:, 2] / DT, lift, rtol=1e-4, atol=1e-3)


def test_mass_in_params_changes_the_fall_as_physics_says():
    """Hover thrust of the 0.027 kg vehicle, carried by 0.027 kg and 0.035 kg bodies,
    for 0.5 s under jit with traced masses: the light one hovers, the heavy one falls
    as the closed form with linear drag, m v' = 4 f - m g + d_z v."""
    masses = jnp.array([0.027, 0.035])
    f = 0.027 * 9.81 / 4
    steps = 250

    def fall(mass, step):
        vp = VehicleParams(mass=mass)
        body = RigidBody(
            jnp.array([0.0, 0, 1]), jnp.array([1.0, 0, 0, 0]), jnp.zeros(3), jnp.zeros(3)
        )
        body, _ = jax.lax.scan(
            lambda b, _: (step(vp, b, jnp.full(4, f), DT), None), body, None, steps
        )
        return body.pos[2]

    z = {
        name: jax.jit(jax.vmap(lambda m, fn=fn: fall(m, fn)))(masses)
        for name, fn in (("mjx", mjx_step), ("analytic", analytic_step))
    }
    t = steps * DT
    m = np.asarray(masses, float)
    a0, k = 4 * f / m - 9.81, 0.0128 / m
    drop = np.where(np.abs(a0) > 0, a0 / k * (t - (1 - np.exp(-k * t)) / k), 0.0)
    np.testing.assert_allclose(z["mjx"], 1.0 + drop, atol=2e-3)
    np.testing.assert_allclose(z["mjx"], z["analytic"], atol=1e-4)
    assert z["mjx"][1] < 0.8 and abs(z["mjx"][0] - 1.0) < 1e-4


def _scripted_commands() -> np.ndarray:
    """Hover, 0.5 m/s forward for 1 s, 72 deg/s yaw for 1 s, 0.5 m/s climb for 0.5 s,
    a diagonal drift: 94 periods of 32 ms (3.008 s). Rows (vx, vy, vz, yaw_rate)."""
    yaw_rate = np.deg2rad(72.0)
    legs = [
        ([0, 0, 0, 0], 8),
        ([0.5, 0, 0, 0], 31),
        ([0, 0, 0, yaw_rate], 31),
        ([0, 0, 0.5, 0], 16),
        ([0.2, -0.2, 0, 0], 8),
    ]
    return np.concatenate([np.tile(np.array(c, np.float32), (n, 1)) for c, n in legs])


@pytest.mark.slow
def test_scripted_flight_agrees_with_analytic_backend():
    commands = jnp.asarray(_scripted_commands())
    final = {}
    for backend in env.BACKENDS:
        params = env.make(backend=backend)

        def fly(params=params):
            def period(sim, command):
                sim = env.control_period(params, sim, command)
                return sim, sim.body.pos

            return jax.lax.scan(period, env.initial_sim(params), commands)

        final[backend] = jax.jit(fly)()
    (sim_a, path_a), (sim_m, path_m) = final["analytic"], final["mjx"]
    np.testing.assert_array_less(np.linalg.norm(path_m - path_a, axis=-1), 0.02)
    yaw_a, yaw_m = (np.rad2deg(quat_to_euler(s.body.quat)[2]) for s in (sim_a, sim_m))
    np.testing.assert_array_less(np.linalg.norm(sim_m.body.pos - sim_a.body.pos), 0.02)
    assert abs((yaw_m - yaw_a + 180) % 360 - 180) < 2.0
    # The script did something: ~0.45 m forward, a ~72 deg turn, a climb still rising.
    travel = sim_a.body.pos - jnp.asarray(env.make().task.start_pos)
    assert travel[0] > 0.3 and travel[2] > 0.1 and 60 < yaw_a < 85


@pytest.mark.slow
def test_env_step_mjx_under_jit_and_vmap_matches_analytic():
    n = 4
    keys = jax.random.split(jax.random.PRNGKey(3), n)
    out = {}
    for backend in env.BACKENDS:
        params = env.make(backend=backend)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
        step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, 0, None)))
        rewards = []
        for i in range(3):
            actions = jax.random.uniform(jax.random.PRNGKey(10 + i), (n, 4), minval=-1, maxval=1)
            obs, state, reward, term, trunc, info = step(keys, state, actions, params)
            rewards.append(reward)
        out[backend] = obs, state, jnp.stack(rewards)
    (obs_a, state_a, r_a), (obs_m, state_m, r_m) = out["analytic"], out["mjx"]
    assert obs_m.shape == (n, env.make().obs_dim)
    assert np.all(np.asarray(state_m.steps) == 3)
    np.testing.assert_allclose(state_m.sim.body.pos, state_a.sim.body.pos, atol=1e-3)
    np.testing.assert_allclose(obs_m, obs_a, atol=2e-3)
    np.testing.assert_allclose(r_m, r_a, atol=2e-2)
    moved = np.linalg.norm(state_a.sim.body.pos - np.array(env.make().task.start_pos), axis=-1)
    assert np.all(moved > 0.02)
