"""Vehicle, rigid-body dynamics and firmware PID: hand-computed constants, analytic
invariants of the physics step, and the closed-loop responses of ``env.md``.

Physics-level tests run on every backend of ``jaxogn.env.BACKENDS``; closed-loop tests
drive ``jaxogn.env.physics_step`` (PID tick, motor lag, rigid body) with
``EnvParams(backend=...)``, all scenarios in one vmapped ``lax.scan`` per backend.
"""

from __future__ import annotations

import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxogn.env import BACKENDS, EnvParams, physics_step
from jaxogn.pid import mix
from jaxogn.sim.dynamics import (
    RigidBody,
    analytic_step,
    drag_force,
    euler_to_quat,
    quat_to_euler,
    quat_to_rotmat,
)
from jaxogn.sim.vehicle import VehicleParams, body_wrench, hover_pwm, motor_lag, pwm_to_thrust

DT = 0.002
HOVER_F = 0.027 * 9.81 / 4  # N per motor, 0.0662175


def rigid_step(backend: str):
    """The rigid-body step ``(vehicle, body, thrust (4,), dt) -> RigidBody`` of a backend."""
    if backend == "analytic":
        return analytic_step
    return importlib.import_module("jaxogn.sim.mjx_backend").mjx_step


def rollout_bodies(backend, vehicle, body, thrust, n):
    """Bodies after each of ``n`` physics steps under constant ``thrust`` (4,) N."""
    step = rigid_step(backend)

    def f(b, _):
        b = step(vehicle, b, thrust, DT)
        return b, b

    return jax.tree.map(np.asarray, jax.jit(lambda b: jax.lax.scan(f, b, None, n)[1])(body))


def body(pos=(0.0, 0.0, 1.0), rpy=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    f = lambda v: jnp.asarray(v, jnp.float32)
    return RigidBody(pos=f(pos), quat=euler_to_quat(*f(rpy)), vel=f(vel), omega=f(omega))


# --- vehicle constants -------------------------------------------------------------------


def test_hover_pwm_is_hand_computed_thrust_base():
    # 0.027 kg * 9.81 / 4 = 0.0662175 N per motor; / 0.12 N * 65535 = 36 163 PWM.
    params = VehicleParams()
    assert float(hover_pwm(params)) == pytest.approx(36163.03, abs=0.1)
    assert abs(float(hover_pwm(params)) - 36160.0) < 5.0
    assert float(pwm_to_thrust(params, jnp.float32(36163.03))) == pytest.approx(HOVER_F, rel=1e-5)
    assert float(pwm_to_thrust(params, jnp.float32(65535.0))) == pytest.approx(0.12, rel=1e-6)
    # The firmware's thrustBase (36 000) is within 0.5 % of hover.
    assert abs(36000.0 / float(hover_pwm(params)) - 1.0) < 0.005


def test_motor_lag_is_exact_first_order_response():
    # A step from 0 to c after one time constant (10 x 2 ms = 0.02 s) reaches c (1 - 1/e).
    params = VehicleParams()
    thrust = jnp.zeros(4)
    command = jnp.array([0.1, 0.05, 0.0, 0.12])
    for _ in range(10):
        thrust = motor_lag(params, thrust, command, DT)
    np.testing.assert_allclose(thrust, command * 0.6321206, rtol=1e-5)


def test_mixing_signs_per_motor():
    # r = roll / 2, p = pitch / 2; roll > 0 (right side down) speeds the left motors M3, M4,
    # pitch > 0 (nose down) the rear motors M2, M3, yaw > 0 (CCW) the CW motors M1, M3.
    np.testing.assert_allclose(mix(30000.0, 1000.0, 0.0, 0.0), [29500, 29500, 30500, 30500])
    np.testing.assert_allclose(mix(30000.0, 0.0, 1000.0, 0.0), [29500, 30500, 30500, 29500])
    np.testing.assert_allclose(mix(30000.0, 0.0, 0.0, 1000.0), [31000, 29000, 31000, 29000])
    # Saturation: 66 000 exceeds 65 535 by 465, taken off all four motors.
    np.testing.assert_allclose(mix(65000.0, 0.0, 0.0, 1000.0), [65535, 63535, 65535, 63535])
    np.testing.assert_allclose(mix(1000.0, 0.0, 0.0, 3000.0), [4000, 0, 4000, 0])
    # Each mixed command produces a body torque of the same sign on that axis only.
    vehicle = VehicleParams()
    for axis in range(3):
        cmd = [0.0, 0.0, 0.0]
        cmd[axis] = 2000.0
        _, torque = body_wrench(vehicle, pwm_to_thrust(vehicle, mix(36000.0, *cmd)))
        assert float(torque[axis]) > 0
        assert np.allclose(np.delete(np.asarray(torque), axis), 0.0, atol=1e-9)


# --- attitude maths ----------------------------------------------------------------------


def test_euler_quaternion_round_trip_and_rotation_matrix():
    rng = np.random.default_rng(0)
    rpy = rng.uniform([-3.1, -1.5, -3.1], [3.1, 1.5, 3.1], size=(256, 3)).astype(np.float32)
    quats = jax.vmap(lambda a: euler_to_quat(a[0], a[1], a[2]))(jnp.asarray(rpy))
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(jax.vmap(quat_to_euler)(quats), rpy, atol=2e-5)

    def rz_ry_rx(r, p, y):
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return rz @ ry @ rx

    mats = jax.vmap(quat_to_rotmat)(quats)
    for i in range(0, 256, 17):
        np.testing.assert_allclose(mats[i], rz_ry_rx(*rpy[i].astype(float)), atol=1e-5)
    # Yaw 90 deg is a quarter turn about z; positive roll lowers the right side (body +y,
    # the left side, goes up); positive pitch lowers the nose.
    np.testing.assert_allclose(euler_to_quat(0.0, 0.0, np.pi / 2), [0.7071068, 0, 0, 0.7071068])
    assert float(quat_to_rotmat(euler_to_quat(0.1, 0.0, 0.0))[2, 1]) > 0
    assert float(quat_to_rotmat(euler_to_quat(0.0, 0.1, 0.0))[2, 0]) < 0


def test_drag_is_body_frame_diagonal_rotated_to_world():
    # Rolled 90 deg: body y points up, body z points to world -y.
    vehicle = VehicleParams()
    quat = euler_to_quat(np.pi / 2, 0.0, 0.0)
    np.testing.assert_allclose(
        drag_force(vehicle, quat, jnp.array([0.0, 0.0, 1.0])), [0, 0, -0.0147], atol=1e-7
    )
    np.testing.assert_allclose(
        drag_force(vehicle, quat, jnp.array([0.0, 1.0, 0.0])), [0, -0.0128, 0], atol=1e-7
    )


# --- physics step invariants (every backend) ---------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_fall_matches_semi_implicit_euler_and_g_t2(backend):
    vehicle = VehicleParams(drag=(0.0, 0.0, 0.0))
    traj = rollout_bodies(backend, vehicle, body(pos=(0.3, -0.2, 5.0)), jnp.zeros(4), 500)
    n = np.arange(1, 501)
    # Semi-implicit Euler: v_n = -g n dt, z_n = z_0 - g dt^2 n (n + 1) / 2.
    np.testing.assert_allclose(traj.vel[:, 2], -9.81 * n * DT, rtol=1e-4)
    np.testing.assert_allclose(traj.pos[:, 2], 5.0 - 9.81 * DT**2 * n * (n + 1) / 2, atol=2e-4)
    # Against g t^2 / 2 after 1 s: 4.905 m, within the scheme's g dt t / 2 = 9.8 mm.
    assert abs((5.0 - traj.pos[-1, 2]) - 4.905) < 0.0100
    np.testing.assert_allclose(traj.pos[:, :2], np.broadcast_to([0.3, -0.2], (500, 2)), atol=1e-6)
    np.testing.assert_allclose(traj.omega, 0.0, atol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pure_yaw_torque_gives_analytic_angular_acceleration(backend):
    # CW motors M1, M3 at f + 0.01 N, CCW motors M2, M4 at f - 0.01 N: no net force change,
    # tau_z = 0.005964552 * 4 * 0.01 = 2.3858e-4 N m, alpha = tau_z / 2.9262e-5 = 8.15331.
    alpha = 8.153307
    thrust = jnp.array([HOVER_F + 0.01, HOVER_F - 0.01, HOVER_F + 0.01, HOVER_F - 0.01])
    traj = rollout_bodies(backend, VehicleParams(), body(), thrust, 100)
    n = np.arange(1, 101)
    np.testing.assert_allclose(traj.omega[:, 2], alpha * DT * n, rtol=1e-4)
    np.testing.assert_allclose(traj.omega[:, :2], 0.0, atol=1e-6)
    yaw = np.asarray(jax.vmap(quat_to_euler)(jnp.asarray(traj.quat)))
    # Exponential-map attitude update with the new rate: yaw_n = alpha dt^2 n (n + 1) / 2.
    np.testing.assert_allclose(yaw[:, 2], alpha * DT**2 * n * (n + 1) / 2, rtol=1e-3, atol=1e-6)
    np.testing.assert_allclose(yaw[:, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(traj.pos, np.broadcast_to([0.0, 0.0, 1.0], (100, 3)), atol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_roll_and_pitch_torque_signs_and_magnitudes(backend):
    # Lever 0.046 / sqrt(2) = 0.0325269 m; four motors offset by 0.01 N give
    # tau = 4 * 0.0325269 * 0.01 = 1.30108e-3 N m: alpha_x = 78.5105, alpha_y = 78.1146.
    d = 0.01
    left_up = jnp.array([HOVER_F - d, HOVER_F - d, HOVER_F + d, HOVER_F + d])
    rear_up = jnp.array([HOVER_F - d, HOVER_F + d, HOVER_F + d, HOVER_F - d])
    roll = rollout_bodies(backend, VehicleParams(), body(), left_up, 1)
    pitch = rollout_bodies(backend, VehicleParams(), body(), rear_up, 1)
    np.testing.assert_allclose(roll.omega[0], [78.51053 * DT, 0, 0], rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(pitch.omega[0], [0, 78.11458 * DT, 0], rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_drag_deceleration_in_one_step(backend):
    # Rolled 90 deg, motors off, drag on: world vz decays by 0.0147 / 0.027 = 0.544444 m/s^2
    # (body y drag) on top of g, world vy by 0.0128 / 0.027 = 0.474074 m/s^2 (body z drag).
    b = body(rpy=(np.pi / 2, 0.0, 0.0), vel=(0.0, 1.0, 1.0))
    out = rollout_bodies(backend, VehicleParams(), b, jnp.zeros(4), 1)
    np.testing.assert_allclose(
        out.vel[0], [0.0, 1.0 - 0.474074 * DT, 1.0 - 10.354444 * DT], rtol=1e-6, atol=1e-6
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_quaternion_stays_unit_while_tumbling(backend):
    # Open-loop asymmetric thrust for 1 s: a tumble reaching ~55 rad/s.
    b = body(rpy=(0.3, -0.2, 1.0), omega=(8.0, -5.0, 3.0))
    thrust = jnp.array([0.02, 0.09, 0.05, 0.11])
    traj = rollout_bodies(backend, VehicleParams(), b, thrust, 500)
    assert np.linalg.norm(traj.omega, axis=1).max() > 40.0
    assert np.all(np.isfinite(traj.quat))
    np.testing.assert_allclose(np.linalg.norm(traj.quat, axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_torque_free_spin_about_z_is_integrated_exactly(backend):
    # Exponential map: a constant 2 rad/s spin turns exactly 2 n dt rad (here 0.5 s).
    vehicle = VehicleParams(drag=(0.0, 0.0, 0.0))
    traj = rollout_bodies(backend, vehicle, body(omega=(0.0, 0.0, 2.0)), jnp.zeros(4), 250)
    yaw = np.unwrap(np.asarray(jax.vmap(quat_to_euler)(jnp.asarray(traj.quat)))[:, 2])
    np.testing.assert_allclose(yaw, 2.0 * DT * np.arange(1, 251), atol=1e-5)


# --- closed loop: PID + motors + rigid body ----------------------------------------------

T_STEPS = 5000  # 10 s of 2 ms physics steps
YAW0 = 2.0  # rad: a non-axis-aligned start heading for the body-frame sign checks
W72 = float(np.deg2rad(72.0))


def _scenarios():
    """name -> (initial yaw rad, commands (T, 4) held at physics step i over [i dt, (i+1) dt))."""
    t = np.arange(T_STEPS) * DT
    first = lambda seconds: (t < seconds - 1e-9).astype(np.float32)

    def cmd(vx=0.0, vy=0.0, vz=0.0, wz=0.0):
        cols = [np.broadcast_to(np.asarray(v, np.float32), (T_STEPS,)) for v in (vx, vy, vz, wz)]
        return np.stack(cols, axis=-1)

    flip = 1.0 - 2.0 * first(1.5)  # +1 for 1.5 s, then -1: a full reversal
    return {
        "hover": (0.0, cmd()),
        "vx": (0.0, cmd(vx=0.5)),
        "vy": (0.0, cmd(vy=0.5)),
        "yaw": (0.0, cmd(wz=W72 * first(1.0))),
        "vz": (0.0, cmd(vz=0.5 * first(2.0))),
        "vx_yawed": (YAW0, cmd(vx=0.5 * first(1.0))),
        "vy_yawed": (YAW0, cmd(vy=0.5 * first(1.0))),
        "vz_yawed": (YAW0, cmd(vz=0.5 * first(1.0))),
        "yaw_yawed": (YAW0, cmd(wz=W72 * first(1.0))),
        "reversal": (0.0, cmd(vx=-0.5 * flip, vy=0.5 * flip, vz=0.5 * flip, wz=W72 * flip)),
    }


@pytest.fixture(scope="module", params=BACKENDS)
def closed_loop(request, build):
    """Trajectories of every scenario: dict name -> dict of (T, ...) arrays, with ``t`` the
    time after each step (s), ``pos``, world ``vel``, ``rpy`` (rad), body-frame ``vel_b``
    (yaw-aligned), ``tilt`` (angle of the body z axis from vertical, rad) and ``pwm``."""
    params = EnvParams(backend=request.param)
    scen = _scenarios()
    sims = build.stack([build.sim(params, (0.0, 0.0, 1.0), yaw) for yaw, _ in scen.values()])
    commands = jnp.asarray(np.stack([c for _, c in scen.values()]))

    def one(sim, cmds):
        def f(s, c):
            s = physics_step(params, s, c)
            return s, (s.body.pos, s.body.vel, s.body.quat, s.motor)

        return jax.lax.scan(f, sim, cmds)[1]

    pos, vel, quat, motor = jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(sims, commands))
    rpy = np.asarray(jax.vmap(jax.vmap(quat_to_euler))(jnp.asarray(quat)))
    cy, sy = np.cos(rpy[..., 2]), np.sin(rpy[..., 2])
    vel_b = np.stack(
        [cy * vel[..., 0] + sy * vel[..., 1], -sy * vel[..., 0] + cy * vel[..., 1]], -1
    )
    tilt = np.arccos(np.clip(1 - 2 * (quat[..., 1] ** 2 + quat[..., 2] ** 2), -1, 1))
    out = {}
    for i, name in enumerate(scen):
        out[name] = dict(
            pos=pos[i],
            vel=vel[i],
            rpy=rpy[i],
            vel_b=vel_b[i],
            tilt=tilt[i],
            pwm=motor[i] / 0.12 * 65535.0,
        )
    out["t"] = (np.arange(T_STEPS) + 1) * DT
    return out


def at(t, seconds):
    """Index of the sample taken at ``seconds``."""
    return int(np.argmin(np.abs(t - seconds)))


def test_hover_holds_within_1cm_for_10s_near_hover_pwm(closed_loop):
    hover = closed_loop["hover"]
    drift = np.linalg.norm(hover["pos"] - [0.0, 0.0, 1.0], axis=1)
    assert drift.max() < 0.01
    settled = hover["pwm"][at(closed_loop["t"], 1.0) :]
    assert np.all(np.abs(settled - 36160.0) < 0.01 * 36160.0)
    assert abs(settled[-1000:].mean() - 36160.0) < 50.0


def test_vx_step_response(closed_loop):
    t, vx = closed_loop["t"], closed_loop["vx"]
    v = vx["vel_b"][:, 0]
    assert np.any(v[t <= 1.0] >= 0.85 * 0.5)
    window = v[at(t, 1.0) : at(t, 3.0) + 1]
    assert window.min() >= 0.80 * 0.5
    assert window.max() <= 1.05 * 0.5
    assert np.rad2deg(vx["tilt"][t <= 3.0].max()) < 20.0
    np.testing.assert_allclose(vx["vel_b"][:, 1], 0.0, atol=0.01)
    np.testing.assert_allclose(vx["pos"][:, 2], 1.0, atol=0.01)


def test_yaw_rate_72_deg_for_1s_turns_72_deg(closed_loop):
    t = closed_loop["t"]
    for name in ("yaw", "yaw_yawed"):
        yaw = np.unwrap(closed_loop[name]["rpy"][:, 2])
        start = YAW0 if name == "yaw_yawed" else 0.0
        assert np.rad2deg(yaw[at(t, 3.0)] - start) == pytest.approx(72.0, abs=4.0)


def test_vz_half_metre_per_second_for_2s_climbs_1m(closed_loop):
    t, z = closed_loop["t"], closed_loop["vz"]["pos"][:, 2]
    assert z[at(t, 5.0)] - 1.0 == pytest.approx(1.0, abs=0.1)
    assert np.all(np.diff(z[: at(t, 1.0)]) > -1e-4)


def test_command_signs_in_the_body_frame(closed_loop):
    """+vx forward, +vy left, +vz up, +yaw rate counter-clockwise, at yaw 0 and yaw 2 rad."""
    t = closed_loop["t"]
    i1 = at(t, 1.0)

    def moved(name):
        return closed_loop[name]["pos"][i1] - [0.0, 0.0, 1.0]

    def direction(v):
        return v / np.linalg.norm(v)

    fwd0, left0 = np.array([1.0, 0.0]), np.array([0.0, 1.0])
    fwd, left = np.array([np.cos(YAW0), np.sin(YAW0)]), np.array([-np.sin(YAW0), np.cos(YAW0)])
    for name, expected in (("vx", fwd0), ("vy", left0), ("vx_yawed", fwd), ("vy_yawed", left)):
        d = moved(name)
        assert np.linalg.norm(d[:2]) > 0.2, name
        assert direction(d[:2]) @ expected > 0.99, name
        assert abs(d[2]) < 0.01, name
    climb = moved("vz_yawed")
    assert climb[2] > 0.2
    assert np.linalg.norm(climb[:2]) < 0.01
    turn = closed_loop["yaw_yawed"]["rpy"][:, 2]
    assert np.rad2deg(np.unwrap(turn)[i1] - YAW0) > 45.0  # CCW, through +/-180 deg
    assert abs(turn[i1]) > np.deg2rad(150.0)


def test_tilt_never_exceeds_20_deg_limit(closed_loop):
    for name in _scenarios():
        rp = np.rad2deg(np.abs(closed_loop[name]["rpy"][:, :2]))
        assert rp.max() < 20.0, name
