"""The physics of one agent step in component form: the package's only statement of it.

Quaternion and rotation helpers, the rigid body (drag of the air-relative velocity,
gravity, Newton-Euler, semi-implicit Euler), the motors (PWM to thrust, first-order
lag), the firmware's cascaded PID and mixer, the area constraint and the hold of one
command over the control periods of an agent step (with the action latency).

*Component form*: a vector is a tuple of same-shaped arrays (or numbers), one per
component (``(x, y, z)``; quaternions ``(w, x, y, z)``), and every function uses
elementwise operations only (no stack, concatenate, slicing, indexing of arrays,
reductions or dots). So the same functions run

* in plain JAX on arrays of any common shape (the ``lax`` executor, ``jaxogn.env``;
  it differentiates with ``jax.grad``), and
* on (BLOCK,) lane vectors inside one Pallas kernel, one env per lane
  (``jaxogn.sim.pallas_kernel``).

Parameters (``Params``: ``VehicleParams``, ``PIDParams``, the flight area) are read
by attribute and index, so each value may be a Python number (baked into the
program), an array (traced: a randomised vehicle, vmapped over envs) or a tuple of
lane arrays (inside the kernel). The vector forms (``sim.dynamics``, ``sim.vehicle``,
``pid``, ``env``, ``task.params.constrain_command``) are state containers and wrappers
that pack their vectors into components and call these functions.

The expressions keep the operation order the vector forms had, term for term (sums
bracketed as written), so that XLA:CPU contracts the same multiply-adds into FMAs.

Units: SI (m, m/s, rad, rad/s, N, s) except inside the PID, which works in the
firmware's units (deg, deg/s, PWM counts in [0, 65535]).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

#: Largest PWM command (uint16).
PWM_MAX = 65535.0
#: quat_integrate's small-angle switch on |omega dt / 2|^2.
_SQ_EPS = 1e-12


class Body(NamedTuple):
    """Rigid body: world position (3-tuple, m), body-to-world unit quaternion (w, x, y,
    z), world linear velocity (3-tuple, m/s), body angular velocity (3-tuple, rad/s)."""

    pos: tuple
    quat: tuple
    vel: tuple
    omega: tuple


class Loop(NamedTuple):
    """Integral and previous measurement of one PID loop (arrays) or a pair (2-tuples)."""

    integ: Any
    prev: Any


class Controller(NamedTuple):
    """PID memory (``pid.PIDState`` in components): the loops (pairs for roll/pitch and
    body x/y), the held (roll, pitch) setpoint (deg, 2-tuple) and base thrust (PWM),
    the altitude (m) and yaw (deg) setpoints and the int32 tick (physics steps)."""

    pos_z: Loop
    vel_xy: Loop
    vel_z: Loop
    att_rp: Loop
    att_yaw: Loop
    rate_rp: Loop
    rate_yaw: Loop
    att_sp: tuple
    thrust: Any
    z_sp: Any
    yaw_sp: Any
    tick: Any


class Sim(NamedTuple):
    """Physical state of one env (or of each lane): body, lagged motor thrusts M1..M4
    (4-tuple, N), controller memory."""

    body: Body
    motor: tuple
    pid: Controller


class Params(NamedTuple):
    """What the physics reads: ``vehicle`` (``VehicleParams``), ``pid``
    (``PIDParams``), the physics step ``dt`` (s), the flight-area corners
    ``area_low``/``area_high`` (3, m) and ``constrain`` (apply the area constraint)."""

    vehicle: Any
    pid: Any
    dt: Any
    area_low: Any
    area_high: Any
    constrain: Any


class Schedule(NamedTuple):
    """The static loop structure of an agent step: ``substeps`` physics steps per
    control period, ``k_min``..``k_max`` periods held, ``unroll`` the physics steps
    of a period, ``unroll_periods`` the periods."""

    substeps: int
    k_min: int
    k_max: int
    unroll: bool = False
    unroll_periods: bool = False


def split(v, n: int) -> tuple:
    """An array of shape (..., n) as the n-tuple of its (...) components."""
    return tuple(v[..., i] for i in range(n))


def stack(components) -> jnp.ndarray:
    """Inverse of ``split``: a tuple of same-shaped arrays -> shape (..., n)."""
    return jnp.stack(components, axis=-1)


# ---- attitude -----------------------------------------------------------------------------


def cross(a, b) -> tuple:
    """``a x b`` of 3-tuples (``jnp.cross``'s operation order)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def quat_mul(a, b) -> tuple:
    """Hamilton product ``a * b`` of (w, x, y, z) 4-tuples."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_to_rotmat(q) -> tuple:
    """Rows of the body-to-world rotation matrix (three 3-tuples) of a unit quaternion."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def euler_to_quat(roll, pitch, yaw) -> tuple:
    """Quaternion 4-tuple of ZYX Euler angles (rad): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler(q) -> tuple:
    """ZYX Euler angles (roll, pitch, yaw), rad, of a unit quaternion; pitch in
    [-pi/2, pi/2]."""
    w, x, y, z = q
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotate(q, v) -> tuple:
    """Body-to-world rotation of the 3-tuple ``v``: ``v + 2 w (u x v) + 2 u x (u x v)``
    with ``q = (w, u)``."""
    u = q[1:]
    t = tuple(2.0 * c for c in cross(u, v))
    ut = cross(u, t)
    return tuple(v[i] + q[0] * t[i] + ut[i] for i in range(3))


def rotate_inverse(q, v) -> tuple:
    """World-to-body rotation of the 3-tuple ``v`` (the conjugate rotation)."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def quat_integrate(q, omega, dt) -> tuple:
    """Rotate ``q`` by the body rate ``omega`` (3-tuple, rad/s) for ``dt`` s:
    ``q * exp(omega dt / 2)``, renormalised; gradient-safe at ``omega = 0`` (the sinc
    and cosine are series below the small-angle switch, double-``where``)."""
    half = tuple(0.5 * dt * w for w in omega)
    sq = half[0] * half[0] + half[1] * half[1] + half[2] * half[2]
    big = sq > _SQ_EPS
    norm = jnp.sqrt(jnp.where(big, sq, 1.0))
    sinc = jnp.where(big, jnp.sin(norm) / norm, 1.0 - sq / 6.0)
    cos = jnp.where(big, jnp.cos(norm), 1.0 - sq / 2.0)
    out = quat_mul(q, (cos, sinc * half[0], sinc * half[1], sinc * half[2]))
    scale = jax.lax.rsqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    return tuple(o * scale for o in out)


# ---- vehicle --------------------------------------------------------------------------------


def pwm_to_thrust(vehicle, pwm):
    """Motor thrust, N, of a PWM command in [0, 65535] (elementwise, any shape)."""
    return pwm / PWM_MAX * vehicle.thrust_max


def motor_lag(vehicle, thrust, command, dt):
    """One exact step of the first-order motor lag towards ``command``, N
    (elementwise, any shape)."""
    alpha = 1.0 - jnp.exp(-dt / vehicle.motor_tau)
    return thrust + alpha * (command - thrust)


def body_wrench(vehicle, thrust) -> tuple[tuple, tuple]:
    """Body-frame force (3-tuple, N) and torque (3-tuple, N m) of the motor thrusts
    M1..M4 (4-tuple, N), X configuration (see ``sim.vehicle``).

    torque = r x (0, 0, f) = (y f, -x f, 0) per motor plus the propellers' reaction
    torques; differences are paired so that balanced thrusts cancel exactly.
    """
    lever = vehicle.arm / jnp.sqrt(2.0)
    f1, f2, f3, f4 = thrust
    zero = 0.0 * f1
    force = (zero, zero, f1 + f2 + f3 + f4)
    torque = (
        lever * ((f3 - f2) + (f4 - f1)),
        -lever * ((f1 - f2) + (f4 - f3)),
        vehicle.yaw_coeff * ((f1 - f2) + (f3 - f4)),
    )
    return force, torque


def drag_force(vehicle, quat, vel, wind=None) -> tuple:
    """World-frame linear drag, N (3-tuple): ``R diag(drag) R^T (v - wind)`` with
    ``vel`` and ``wind`` world m/s 3-tuples (``wind`` ``None``: still air)."""
    air = vel if wind is None else tuple(vel[i] - wind[i] for i in range(3))
    body = rotate_inverse(quat, air)
    return rotate(quat, tuple(vehicle.drag[i] * body[i] for i in range(3)))


def accelerations(vehicle, body: Body, thrust, wind=None) -> tuple[tuple, tuple]:
    """Newton-Euler accelerations under motor ``thrust`` (4-tuple, N) in ``wind``
    (3-tuple, world m/s, or ``None``): (linear, world frame, m/s^2; angular, body
    frame, rad/s^2), 3-tuples."""
    force_b, torque_b = body_wrench(vehicle, thrust)
    g = vehicle.gravity
    gravity = (0.0 * g, 0.0 * g, -1.0 * g)
    thrust_w = rotate(body.quat, force_b)
    drag = drag_force(vehicle, body.quat, body.vel, wind)
    lin = tuple((thrust_w[i] + drag[i]) / vehicle.mass + gravity[i] for i in range(3))
    inertia = vehicle.inertia
    gyro = cross(body.omega, tuple(inertia[i] * body.omega[i] for i in range(3)))
    ang = tuple((torque_b[i] - gyro[i]) / inertia[i] for i in range(3))
    return lin, ang


def rigid_body_step(vehicle, body: Body, thrust, dt, wind=None) -> Body:
    """Advance the body by ``dt`` s under motor ``thrust`` (4-tuple, N) in ``wind``
    (3-tuple, world m/s, or ``None``), semi-implicit Euler: velocities first, positions
    with the new velocities (as MuJoCo's Euler integrator)."""
    lin, ang = accelerations(vehicle, body, thrust, wind)
    vel = tuple(body.vel[i] + dt * lin[i] for i in range(3))
    omega = tuple(body.omega[i] + dt * ang[i] for i in range(3))
    pos = tuple(body.pos[i] + dt * vel[i] for i in range(3))
    return Body(pos=pos, quat=quat_integrate(body.quat, omega, dt), vel=vel, omega=omega)


# ---- the cascaded PID -----------------------------------------------------------------------


def wrap_deg(angle):
    """Wrap degrees to [-180, 180) (elementwise, any shape)."""
    return (angle + 180.0) % 360.0 - 180.0


def measure(body: Body) -> dict:
    """What the loops read, in firmware units: altitude ``z`` (m), yaw-aligned body
    velocity ``vel_xy`` (2-tuple, m/s), ``vz`` (m/s), ``att_rp`` (roll, pitch, deg),
    ``yaw`` (deg), ``rate_rp`` (2-tuple, deg/s) and ``rate_yaw`` (deg/s)."""
    roll, pitch, yaw = (jnp.rad2deg(a) for a in quat_to_euler(body.quat))
    c, s = jnp.cos(jnp.deg2rad(yaw)), jnp.sin(jnp.deg2rad(yaw))
    vx, vy, vz = body.vel
    return {
        "z": body.pos[2],
        "vel_xy": (c * vx + s * vy, -s * vx + c * vy),
        "vz": vz,
        "att_rp": (roll, pitch),
        "yaw": yaw,
        "rate_rp": (jnp.rad2deg(body.omega[0]), jnp.rad2deg(body.omega[1])),
        "rate_yaw": jnp.rad2deg(body.omega[2]),
    }


def pid_loop(gains, state: Loop, error, measured, dt, meas_delta=None):
    """One PID update (derivative on the measurement, integral and output clamped) of
    one loop: ``(output, new Loop)``; ``gains`` has ``kp, ki, kd, i_limit, out_limit``."""
    integ = jnp.clip(state.integ + error * dt, -gains.i_limit, gains.i_limit)
    delta = measured - state.prev if meas_delta is None else meas_delta
    out = gains.kp * error + gains.ki * integ - gains.kd * delta / dt
    return jnp.clip(out, -gains.out_limit, gains.out_limit), Loop(integ, measured)


def pair_loop(gains, state: Loop, error, measured, dt):
    """``pid_loop`` of a pair of loops (2-tuples): ``(outputs 2-tuple, new Loop)``."""
    steps = [
        pid_loop(gains, Loop(state.integ[i], state.prev[i]), error[i], measured[i], dt)
        for i in range(2)
    ]
    outs = tuple(out for out, _ in steps)
    return outs, Loop(tuple(s.integ for _, s in steps), tuple(s.prev for _, s in steps))


def mix(thrust, roll, pitch, yaw) -> tuple:
    """Legacy quad-X mixing of PWM-unit commands into four motor PWMs (4-tuple).

    ``roll`` > 0 lowers the right side, ``pitch`` > 0 lowers the nose, ``yaw`` > 0
    turns counter-clockwise. Saturation above 65535 is taken off all four motors.
    """
    r, p = roll / 2.0, -pitch / 2.0
    motors = (
        thrust - r + p + yaw,
        thrust - r - p - yaw,
        thrust + r - p + yaw,
        thrust + r + p - yaw,
    )
    peak = jnp.maximum(jnp.maximum(motors[0], motors[1]), jnp.maximum(motors[2], motors[3]))
    excess = jnp.maximum(peak - PWM_MAX, 0.0)
    return tuple(jnp.clip(m - excess, 0.0, PWM_MAX) for m in motors)


def _outer(params, state: Controller, command, m: dict, dt_outer):
    """The 100 Hz position/velocity loops: the held setpoints and their loop states."""
    vz_sp, pos_z = pid_loop(params.pos_z, state.pos_z, state.z_sp - m["z"], m["z"], dt_outer)
    error = (command[0] - m["vel_xy"][0], command[1] - m["vel_xy"][1])
    vxy, vel_xy = pair_loop(params.vel_xy, state.vel_xy, error, m["vel_xy"], dt_outer)
    att_sp = tuple(jnp.clip(a, -params.rp_limit, params.rp_limit) for a in (-vxy[1], vxy[0]))
    raw, vel_z = pid_loop(params.vel_z, state.vel_z, vz_sp - m["vz"], m["vz"], dt_outer)
    thrust = jnp.clip(
        jnp.maximum(raw * params.thrust_scale + params.thrust_base, params.thrust_min), 0.0, PWM_MAX
    )
    return {"att_sp": att_sp, "thrust": thrust, "pos_z": pos_z, "vel_xy": vel_xy, "vel_z": vel_z}


def pid_step(params, state: Controller, command, body: Body, dt) -> tuple[Controller, tuple]:
    """One 500 Hz controller tick.

    Args:
        params: ``PIDParams``.  state: controller memory.
        command: (vx_body m/s, vy_body m/s, vz m/s, yaw rate rad/s) 4-tuple.
        body: the measured vehicle state.  dt: physics step, s.

    Returns:
        (new memory, motor PWM commands 4-tuple in [0, 65535]).
    """
    m = measure(body)
    z_sp = state.z_sp + command[2] * dt
    state = state._replace(z_sp=z_sp)
    do_outer = state.tick % params.outer_every == 0
    outer = _outer(params, state, command, m, dt * params.outer_every)
    held = {name: getattr(state, name) for name in outer}
    state = state._replace(
        **jax.tree.map(lambda new, old: jnp.where(do_outer, new, old), outer, held)
    )

    yaw_sp = wrap_deg(state.yaw_sp + jnp.rad2deg(command[3]) * dt)
    error = tuple(state.att_sp[i] - m["att_rp"][i] for i in range(2))
    rate_sp_rp, att_rp = pair_loop(params.att_rp, state.att_rp, error, m["att_rp"], dt)
    yaw_delta = wrap_deg(m["yaw"] - state.att_yaw.prev)
    rate_sp_yaw, att_yaw = pid_loop(
        params.att_yaw, state.att_yaw, wrap_deg(yaw_sp - m["yaw"]), m["yaw"], dt, yaw_delta
    )
    error = tuple(rate_sp_rp[i] - m["rate_rp"][i] for i in range(2))
    out_rp, rate_rp = pair_loop(params.rate_rp, state.rate_rp, error, m["rate_rp"], dt)
    out_yaw, rate_yaw = pid_loop(
        params.rate_yaw, state.rate_yaw, rate_sp_yaw - m["rate_yaw"], m["rate_yaw"], dt
    )
    pwm = mix(state.thrust, out_rp[0], out_rp[1], out_yaw)
    new = state._replace(
        att_rp=att_rp,
        att_yaw=att_yaw,
        rate_rp=rate_rp,
        rate_yaw=rate_yaw,
        yaw_sp=yaw_sp,
        tick=state.tick + 1,
    )
    return new, pwm


# ---- the task's area constraint and the agent step ------------------------------------------


def constrain_command(area_low, area_high, constrain, command, pos, yaw) -> tuple:
    """Zero every velocity component that would carry the vehicle further outside.

    The body-frame (vx, vy) of ``command`` (4-tuple: vx_body, vy_body, vz m/s, yaw
    rate rad/s) is rotated into the world by ``yaw`` (rad); a world component pointing
    away from the area (corners ``area_low``, ``area_high``, m) on an axis where ``pos``
    (3-tuple, m) is already outside is zeroed when ``constrain``, and the result is
    rotated back. Same for vz. Returns the 4-tuple command.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    world = (c * command[0] - s * command[1], s * command[0] + c * command[1], command[2])
    outward = tuple(
        ((pos[i] > area_high[i]) & (world[i] > 0)) | ((pos[i] < area_low[i]) & (world[i] < 0))
        for i in range(3)
    )
    on = jnp.asarray(constrain, bool)
    world = tuple(jnp.where(outward[i] & on, 0.0, world[i]) for i in range(3))
    return (c * world[0] + s * world[1], -s * world[0] + c * world[1], world[2], command[3])


def physics_step(p: Params, sim: Sim, command, wind=None, rigid_step=rigid_body_step) -> Sim:
    """One physics step of ``p.dt`` s: PID tick, motor lag, rigid body in ``wind``
    (3-tuple, world m/s, or ``None``); ``rigid_step`` has ``rigid_body_step``'s
    signature (another backend's rigid body)."""
    pid, pwm = pid_step(p.pid, sim.pid, command, sim.body, p.dt)
    motor = tuple(
        motor_lag(p.vehicle, sim.motor[i], pwm_to_thrust(p.vehicle, pwm[i]), p.dt) for i in range(4)
    )
    body = rigid_step(p.vehicle, sim.body, motor, p.dt, wind)
    return Sim(body=body, motor=motor, pid=pid)


def control_period(
    p: Params, sim: Sim, command, substeps: int, unroll: bool, wind=None, rigid_step=rigid_body_step
) -> Sim:
    """One control period: the area constraint, then ``substeps`` physics steps with
    the constrained command held (unrolled, or a ``fori_loop``)."""
    yaw = quat_to_euler(sim.body.quat)[2]
    command = constrain_command(p.area_low, p.area_high, p.constrain, command, sim.body.pos, yaw)

    def step(_, s):
        return physics_step(p, s, command, wind, rigid_step)

    if unroll:
        for i in range(substeps):
            sim = step(i, sim)
        return sim
    return jax.lax.fori_loop(0, substeps, step, sim)


def hold_action(
    p: Params,
    schedule: Schedule,
    sim: Sim,
    command,
    periods,
    wind=None,
    latency=None,
    previous=None,
    rigid_step=rigid_body_step,
) -> Sim:
    """One agent step: hold ``command`` for ``periods`` control periods.

    ``schedule.k_max`` periods run and those ``>= periods`` are masked to no-ops (no
    mask when ``k_min == k_max``); with a ``latency`` (int32, control periods) the
    ``previous`` command is held for the first ``latency`` periods.

    Args:
        p: parameters.  schedule: the static loop structure.
        sim: state, components of one shape B (or numbers).
        command, previous: 4-tuples of B (vx_body, vy_body, vz m/s, yaw rate rad/s).
        periods: int32 of B, control periods to hold (``k_min <= periods <= k_max``).
        wind: 3-tuple of B, world m/s (``None``: still air).
        latency: int32 of B (``None``: none).

    Returns:
        the state after the agent step.
    """

    def command_at(j):
        if latency is None:
            return command
        late = j < latency
        return tuple(jnp.where(late, previous[i], command[i]) for i in range(4))

    def period(j, s):
        new = control_period(
            p, s, command_at(j), schedule.substeps, schedule.unroll, wind, rigid_step
        )
        if schedule.k_min == schedule.k_max:
            return new
        return jax.tree.map(lambda n, o: jnp.where(j < periods, n, o), new, s)

    unroll = schedule.k_max if schedule.unroll_periods else 1
    return jax.lax.fori_loop(0, schedule.k_max, period, sim, unroll=unroll)
