"""The physics of an agent step in component form: the package's only statement of it.

Quaternion and rotation helpers, the rigid body (drag of the air-relative velocity,
gravity, Newton-Euler, semi-implicit Euler), the motors (PWM to thrust, first-order
lag), the firmware's cascaded PID and mixer, the area constraint and the hold of one
command over the control periods of an agent step (with the action latency).

*Component form*: no reductions, dots or matrix maths; every function takes and
builds its vectors component by component, and a vector is either

* arrays of shape (n,) (the vector forms' vectors, under ``vmap`` for many envs): the
  ``lax`` executor (``jaxogn.env``, the reference; it differentiates with ``jax.grad``)
  runs the physics on them, so XLA sees the graph the vector forms always had, or
* ``Vec``, the tuple of a vector's n components (arrays of any common shape), whose
  arithmetic is per component: the Pallas executor (``jaxogn.sim.pallas_kernel``) runs
  the same functions on (BLOCK,) lane vectors inside one kernel, one env per lane;
  on a ``Vec`` every operation is elementwise (its indexing is the tuple's).

A function builds a vector from components with ``vector(components, like)``, in the
kind of its ``like`` argument (a stack of an array, or a ``Vec``), and applies ``jnp``
functions to vectors through ``elementwise``. Parameters (``Params``) are read by
attribute, so each value may be a Python number (baked into the program), an array
(traced: a randomised vehicle, vmapped over envs) or a ``Vec`` of lane arrays (inside
the kernel). The vector-form modules (``sim.dynamics``, ``sim.vehicle``, ``pid``,
``env``, ``task.params.constrain_command``) are state containers and thin wrappers.

The lax executor must give the numbers the vector forms gave (tests hold a training
chunk at 1e-5 relative): XLA:CPU decides fusions, hence which multiply-adds become
FMAs, from the graph, and an operation on a stacked vector fuses differently from the
same operation on its components. So each expression keeps the vector forms'
structure: which values are vectors, which components, and the order of every sum.

Units: SI (m, m/s, rad, rad/s, N, s) except inside the PID, which works in the
firmware's units (deg, deg/s, PWM counts in [0, 65535]).
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

#: Largest PWM command (uint16).
PWM_MAX = 65535.0
#: quat_integrate's small-angle switch on |omega dt / 2|^2.
_SQ_EPS = 1e-12


# ---- vectors --------------------------------------------------------------------------------


class Vec(tuple):
    """A vector as the tuple of its components (same-shaped arrays or numbers), with
    per-component arithmetic and comparisons; a number or array operand is broadcast
    over the components. Slicing gives a ``Vec``; a pytree node."""

    def _pairs(self, other):
        other = other if isinstance(other, tuple) else (other,) * len(self)
        return zip(self, other, strict=True)

    def _map(self, other, op):
        return Vec(op(a, b) for a, b in self._pairs(other))

    def __getitem__(self, index):
        item = tuple.__getitem__(self, index)
        return Vec(item) if isinstance(index, slice) else item

    def __add__(self, other):
        return self._map(other, lambda a, b: a + b)

    def __radd__(self, other):
        return self._map(other, lambda a, b: b + a)

    def __sub__(self, other):
        return self._map(other, lambda a, b: a - b)

    def __rsub__(self, other):
        return self._map(other, lambda a, b: b - a)

    def __mul__(self, other):
        return self._map(other, lambda a, b: a * b)

    def __rmul__(self, other):
        return self._map(other, lambda a, b: b * a)

    def __truediv__(self, other):
        return self._map(other, lambda a, b: a / b)

    def __rtruediv__(self, other):
        return self._map(other, lambda a, b: b / a)

    def __neg__(self):
        return Vec(-a for a in self)

    def __gt__(self, other):
        return self._map(other, lambda a, b: a > b)

    def __lt__(self, other):
        return self._map(other, lambda a, b: a < b)

    def __and__(self, other):
        return self._map(other, lambda a, b: a & b)

    def __or__(self, other):
        return self._map(other, lambda a, b: a | b)


jax.tree_util.register_pytree_node(Vec, lambda v: (tuple(v), None), lambda _, c: Vec(c))


def vector(components, like=None):
    """A vector of ``components`` in the kind of ``like``: a ``Vec`` when ``like`` is
    one, else the stacked array (shape (n,) + the components' shape)."""
    return Vec(components) if isinstance(like, Vec) else jnp.stack(components)


def join(parts, like=None):
    """The vector of the components of ``parts`` (vectors and single components), in
    the kind of ``like``: ``jnp.concatenate`` for arrays."""
    if not isinstance(like, Vec):
        return jnp.concatenate([part if jnp.ndim(part) else part[None] for part in parts])
    return Vec(c for part in parts for c in (part if isinstance(part, tuple) else (part,)))


def constant(values, like=None):
    """A parameter vector (a tuple of numbers, an array, or a ``Vec``) in the kind of
    ``like``."""
    return Vec(values) if isinstance(like, Vec) else jnp.asarray(values)


def elementwise(fn):
    """``fn`` (a ``jnp`` function) applied per component when an argument is a ``Vec``."""

    @functools.wraps(fn)
    def apply(*args):
        vecs = [a for a in args if isinstance(a, Vec)]
        if not vecs:
            return fn(*args)
        return Vec(
            fn(*(a[i] if isinstance(a, Vec) else a for a in args)) for i in range(len(vecs[0]))
        )

    return apply


clip = elementwise(jnp.clip)
where = elementwise(jnp.where)
maximum = elementwise(jnp.maximum)
rad2deg = elementwise(jnp.rad2deg)


def split(v, n: int) -> Vec:
    """An array of shape (..., n) as the ``Vec`` of its (...) components."""
    return Vec(v[..., i] for i in range(n))


def stack(components) -> jnp.ndarray:
    """Inverse of ``split``: components of shape (...) -> an array of shape (..., n)."""
    return jnp.stack(components, axis=-1)


# ---- state and parameters -------------------------------------------------------------------


class Body(NamedTuple):
    """Rigid body: world position (3, m), body-to-world unit quaternion (w, x, y, z),
    world linear velocity (3, m/s), body angular velocity (3, rad/s)."""

    pos: Any
    quat: Any
    vel: Any
    omega: Any


class Loop(NamedTuple):
    """Integral and previous measurement of one PID loop, or of a pair (2-vectors)."""

    integ: Any
    prev: Any


class Controller(NamedTuple):
    """PID memory: the loops (pairs for roll/pitch and body x/y), the held (roll,
    pitch) setpoint (deg, 2-vector) and base thrust (PWM), the altitude (m) and yaw
    (deg) setpoints and the int32 tick (physics steps)."""

    pos_z: Loop
    vel_xy: Loop
    vel_z: Loop
    att_rp: Loop
    att_yaw: Loop
    rate_rp: Loop
    rate_yaw: Loop
    att_sp: Any
    thrust: Any
    z_sp: Any
    yaw_sp: Any
    tick: Any


class Sim(NamedTuple):
    """Physical state: body, lagged motor thrusts M1..M4 (4-vector, N), PID memory."""

    body: Body
    motor: Any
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
    of a period, ``unroll_periods`` the periods, and ``masked_scan``: the masked
    periods as a ``scan`` over the period index (the lax executor) or a
    ``fori_loop`` (the kernel, whose Triton lowering takes loops without inputs)."""

    substeps: int
    k_min: int
    k_max: int
    unroll: bool = False
    unroll_periods: bool = False
    masked_scan: bool = True


# ---- attitude -------------------------------------------------------------------------------


def cross(a, b):
    """``a x b`` of 3-vectors (``jnp.cross``'s operation order)."""
    return vector(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]], a
    )


def quat_mul(a, b):
    """Hamilton product ``a * b`` of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return vector(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        a,
    )


def quat_to_rotmat(q):
    """Rotation matrix of a unit quaternion (body to world): the rows' vectors stacked
    (3, 3) for an array, a ``Vec`` of row ``Vec``s for a ``Vec``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return vector([vector(row, q) for row in rows], q)


def euler_to_quat(roll, pitch, yaw, like=None):
    """Quaternion of ZYX Euler angles (rad): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    return vector(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        like,
    )


def quat_to_euler(q):
    """ZYX Euler angles (roll, pitch, yaw), rad, a 3-vector; pitch in [-pi/2, pi/2]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return vector([roll, pitch, yaw], q)


def rotate(q, v):
    """Body-to-world rotation of the 3-vector ``v`` by the unit quaternion ``q``:
    ``v + 2 w (u x v) + 2 u x (u x v)`` with ``q = (w, u)``."""
    u = q[1:]
    t = 2.0 * cross(u, v)
    return v + q[0] * t + cross(u, t)


def rotate_inverse(q, v):
    """World-to-body rotation of the 3-vector ``v`` (the conjugate rotation)."""
    return rotate(q * constant((1.0, -1.0, -1.0, -1.0), q), v)


def quat_integrate(q, omega, dt):
    """Rotate ``q`` by the body rate ``omega`` (rad/s) for ``dt`` s (exponential map):
    ``q * exp(omega dt / 2)``, renormalised; gradient-safe at ``omega = 0`` (the sinc
    and cosine are series below the small-angle switch, double-``where``)."""
    half = 0.5 * dt * omega
    sq = half[0] * half[0] + half[1] * half[1] + half[2] * half[2]
    safe = jnp.where(sq > _SQ_EPS, sq, 1.0)
    norm = jnp.sqrt(safe)
    sinc = jnp.where(sq > _SQ_EPS, jnp.sin(norm) / norm, 1.0 - sq / 6.0)
    cos = jnp.where(sq > _SQ_EPS, jnp.cos(norm), 1.0 - sq / 2.0)
    dq = join([cos, sinc * half], q)
    out = quat_mul(q, dq)
    return out * jax.lax.rsqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)


# ---- vehicle --------------------------------------------------------------------------------


def pwm_to_thrust(vehicle, pwm):
    """Thrust of each motor, N, from PWM commands in [0, 65535] (battery-compensated)."""
    return pwm / PWM_MAX * vehicle.thrust_max


def motor_lag(vehicle, thrust, command, dt):
    """One exact step of the first-order motor lag, N, shape like ``thrust``."""
    alpha = 1.0 - jnp.exp(-dt / vehicle.motor_tau)
    return thrust + alpha * (command - thrust)


def body_wrench(vehicle, thrust):
    """Total body-frame force (N) and torque (N m), 3-vectors, of the motor thrusts
    M1..M4 (4-vector, N), X configuration (see ``sim.vehicle``).

    torque = r x (0, 0, f) = (y f, -x f, 0) per motor plus the propellers' reaction
    torques; differences are paired so that balanced thrusts cancel exactly.
    """
    lever = vehicle.arm / jnp.sqrt(2.0)
    f1, f2, f3, f4 = thrust[0], thrust[1], thrust[2], thrust[3]
    zero = 0.0 * f1
    force = vector([zero, zero, f1 + f2 + f3 + f4], thrust)
    torque = vector(
        [
            lever * ((f3 - f2) + (f4 - f1)),
            -lever * ((f1 - f2) + (f4 - f3)),
            vehicle.yaw_coeff * ((f1 - f2) + (f3 - f4)),
        ],
        thrust,
    )
    return force, torque


def drag_force(vehicle, quat, vel, wind=None):
    """World-frame linear drag, N: ``R diag(drag) R^T (v - wind)``, with ``vel`` and
    ``wind`` world m/s 3-vectors (``wind`` ``None``: still air)."""
    air = vel if wind is None else vel - wind
    return rotate(quat, constant(vehicle.drag, quat) * rotate_inverse(quat, air))


def accelerations(vehicle, body: Body, thrust, wind=None):
    """Newton-Euler accelerations under motor ``thrust`` (4-vector, N) in ``wind``
    (3-vector, world m/s, or ``None``): (linear, world frame, m/s^2; angular, body
    frame, rad/s^2), 3-vectors."""
    force_b, torque_b = body_wrench(vehicle, thrust)
    gravity = constant((0.0, 0.0, -1.0), body.quat) * vehicle.gravity
    lin = (
        rotate(body.quat, force_b) + drag_force(vehicle, body.quat, body.vel, wind)
    ) / vehicle.mass + gravity
    inertia = constant(vehicle.inertia, body.quat)
    gyro = cross(body.omega, inertia * body.omega)
    ang = (torque_b - gyro) / inertia
    return lin, ang


def rigid_body_step(vehicle, body: Body, thrust, dt, wind=None) -> Body:
    """Advance the body by ``dt`` s under motor ``thrust`` (4-vector, N) in ``wind``
    (3-vector, world m/s, or ``None``), semi-implicit Euler: velocities first,
    positions with the new velocities (as MuJoCo's Euler integrator)."""
    lin, ang = accelerations(vehicle, body, thrust, wind)
    vel = body.vel + dt * lin
    omega = body.omega + dt * ang
    return Body(
        pos=body.pos + dt * vel, quat=quat_integrate(body.quat, omega, dt), vel=vel, omega=omega
    )


# ---- the cascaded PID -----------------------------------------------------------------------


def wrap_deg(angle):
    """Wrap degrees to [-180, 180) (elementwise)."""
    return (angle + 180.0) % 360.0 - 180.0


def measure(body: Body) -> dict:
    """What the loops read, in firmware units: altitude ``z`` (m), yaw-aligned body
    velocity ``vel_xy`` (2-vector, m/s), ``vz`` (m/s), ``att_rp`` (roll, pitch, deg),
    ``yaw`` (deg), ``rate_rp`` (2-vector, deg/s) and ``rate_yaw`` (deg/s)."""
    roll, pitch, yaw = rad2deg(quat_to_euler(body.quat))
    c, s = jnp.cos(jnp.deg2rad(yaw)), jnp.sin(jnp.deg2rad(yaw))
    vx, vy, vz = body.vel
    return {
        "z": body.pos[2],
        "vel_xy": vector([c * vx + s * vy, -s * vx + c * vy], body.vel),
        "vz": vz,
        "att_rp": vector([roll, pitch], body.vel),
        "yaw": yaw,
        "rate_rp": rad2deg(body.omega[:2]),
        "rate_yaw": rad2deg(body.omega[2]),
    }


def pid_loop(gains, state: Loop, error, measured, dt, meas_delta=None):
    """One PID update (derivative on the measurement, integral and output clamped) of
    a loop or a pair: ``(output, new Loop)``; ``gains`` has ``kp, ki, kd, i_limit,
    out_limit`` (``inf``: unclamped)."""
    integ = clip(state.integ + error * dt, -gains.i_limit, gains.i_limit)
    delta = measured - state.prev if meas_delta is None else meas_delta
    out = gains.kp * error + gains.ki * integ - gains.kd * delta / dt
    return clip(out, -gains.out_limit, gains.out_limit), Loop(integ, measured)


def mix(thrust, roll, pitch, yaw, like=None):
    """Legacy quad-X mixing of PWM-unit commands into four motor PWMs (a 4-vector of
    the kind of ``like``).

    ``roll`` > 0 lowers the right side, ``pitch`` > 0 lowers the nose, ``yaw`` > 0
    turns counter-clockwise. Saturation above 65535 is taken off all four motors.
    """
    r, p = roll / 2.0, -pitch / 2.0
    motors = vector(
        [thrust - r + p + yaw, thrust - r - p - yaw, thrust + r - p + yaw, thrust + r + p - yaw],
        like,
    )
    peak = jnp.maximum(jnp.maximum(motors[0], motors[1]), jnp.maximum(motors[2], motors[3]))
    motors = motors - jnp.maximum(peak - PWM_MAX, 0.0)
    return clip(motors, 0.0, PWM_MAX)


def _outer(params, state: Controller, command, m: dict, dt_outer):
    """The 100 Hz position/velocity loops: (att_sp, thrust, their loop states)."""
    vz_sp, pos_z = pid_loop(params.pos_z, state.pos_z, state.z_sp - m["z"], m["z"], dt_outer)
    vxy, vel_xy = pid_loop(
        params.vel_xy, state.vel_xy, command[:2] - m["vel_xy"], m["vel_xy"], dt_outer
    )
    att_sp = clip(vector([-vxy[1], vxy[0]], command), -params.rp_limit, params.rp_limit)
    raw, vel_z = pid_loop(params.vel_z, state.vel_z, vz_sp - m["vz"], m["vz"], dt_outer)
    thrust = jnp.clip(
        jnp.maximum(raw * params.thrust_scale + params.thrust_base, params.thrust_min), 0.0, PWM_MAX
    )
    return att_sp, thrust, pos_z, vel_xy, vel_z


def pid_step(params, state: Controller, command, body: Body, dt):
    """One 500 Hz controller tick.

    Args:
        params: ``PIDParams``.  state: controller memory.
        command: (vx_body m/s, vy_body m/s, vz m/s, yaw rate rad/s), a 4-vector.
        body: the measured vehicle state.  dt: physics step, s.

    Returns:
        (new memory, motor PWM commands, a 4-vector in [0, 65535]).
    """
    m = measure(body)
    z_sp = state.z_sp + command[2] * dt
    state = state._replace(z_sp=z_sp)
    do_outer = state.tick % params.outer_every == 0
    outer = _outer(params, state, command, m, dt * params.outer_every)
    held = (state.att_sp, state.thrust, state.pos_z, state.vel_xy, state.vel_z)
    att_sp, thrust, pos_z, vel_xy, vel_z = jax.tree.map(
        lambda new, old: jnp.where(do_outer, new, old), outer, held
    )

    yaw_sp = wrap_deg(state.yaw_sp + jnp.rad2deg(command[3]) * dt)
    rate_sp_rp, att_rp = pid_loop(
        params.att_rp, state.att_rp, att_sp - m["att_rp"], m["att_rp"], dt
    )
    yaw_err = wrap_deg(yaw_sp - m["yaw"])
    rate_sp_yaw, att_yaw = pid_loop(
        params.att_yaw,
        state.att_yaw,
        yaw_err,
        m["yaw"],
        dt,
        wrap_deg(m["yaw"] - state.att_yaw.prev),
    )
    out_rp, rate_rp = pid_loop(
        params.rate_rp, state.rate_rp, rate_sp_rp - m["rate_rp"], m["rate_rp"], dt
    )
    out_yaw, rate_yaw = pid_loop(
        params.rate_yaw, state.rate_yaw, rate_sp_yaw - m["rate_yaw"], m["rate_yaw"], dt
    )
    pwm = mix(thrust, out_rp[0], out_rp[1], out_yaw, command)
    new = Controller(
        pos_z=pos_z,
        vel_xy=vel_xy,
        vel_z=vel_z,
        att_rp=att_rp,
        att_yaw=att_yaw,
        rate_rp=rate_rp,
        rate_yaw=rate_yaw,
        att_sp=att_sp,
        thrust=thrust,
        z_sp=z_sp,
        yaw_sp=yaw_sp,
        tick=state.tick + 1,
    )
    return new, pwm


# ---- the task's area constraint and the agent step ------------------------------------------


def constrain_command(area_low, area_high, constrain, command, pos, yaw):
    """Zero every velocity component that would carry the vehicle further outside.

    The body-frame (vx, vy) of ``command`` (a 4-vector: vx_body, vy_body, vz m/s, yaw
    rate rad/s) is rotated into the world by ``yaw`` (rad); a world component pointing
    away from the area (corners ``area_low``, ``area_high``, m) on an axis where ``pos``
    (3-vector, m) is already outside is zeroed when ``constrain``, and the result is
    rotated back. Same for vz. Returns the command.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    world = vector(
        [c * command[0] - s * command[1], s * command[0] + c * command[1], command[2]], command
    )
    lo, hi = constant(area_low, command), constant(area_high, command)
    outward = ((pos > hi) & (world > 0)) | ((pos < lo) & (world < 0))
    on = constrain if isinstance(command, Vec) else jnp.asarray(constrain, bool)
    world = where(outward & on, 0.0, world)
    body_xy = vector([c * world[0] + s * world[1], -s * world[0] + c * world[1]], command)
    return join([body_xy, world[2:], command[3:]], command)


def physics_step(p: Params, sim: Sim, command, wind=None, rigid_step=rigid_body_step) -> Sim:
    """One physics step of ``p.dt`` s: PID tick, motor lag, rigid body in ``wind``
    (3-vector, world m/s, or ``None``); ``rigid_step`` has ``rigid_body_step``'s
    signature (another backend's rigid body)."""
    pid, pwm = pid_step(p.pid, sim.pid, command, sim.body, p.dt)
    motor = motor_lag(p.vehicle, sim.motor, pwm_to_thrust(p.vehicle, pwm), p.dt)
    body = rigid_step(p.vehicle, sim.body, motor, p.dt, wind)
    return Sim(body=body, motor=motor, pid=pid)


def control_period(
    p: Params, sim: Sim, command, substeps: int, unroll: bool, wind=None, rigid_step=rigid_body_step
) -> Sim:
    """One control period: the area constraint, then ``substeps`` physics steps with
    the constrained command held (unrolled, or a ``fori_loop``)."""
    yaw = quat_to_euler(sim.body.quat)[2]
    command = constrain_command(p.area_low, p.area_high, p.constrain, command, sim.body.pos, yaw)
    if unroll:
        for _ in range(substeps):
            sim = physics_step(p, sim, command, wind, rigid_step)
        return sim
    return jax.lax.fori_loop(
        0, substeps, lambda _, s: physics_step(p, s, command, wind, rigid_step), sim
    )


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
        p: parameters.  schedule: the static loop structure.  sim: the state.
        command, previous: 4-vectors (vx_body, vy_body, vz m/s, yaw rate rad/s).
        periods: int32, control periods to hold (``k_min <= periods <= k_max``).
        wind: 3-vector, world m/s (``None``: still air).
        latency: int32 (``None``: none).

    Returns:
        the state after the agent step.
    """
    unroll = schedule.k_max if schedule.unroll_periods else 1

    def command_at(j):
        return command if latency is None else where(j < latency, previous, command)

    def run(s, j):
        return control_period(
            p, s, command_at(j), schedule.substeps, schedule.unroll, wind, rigid_step
        )

    if schedule.k_min == schedule.k_max:
        return jax.lax.fori_loop(0, schedule.k_max, lambda j, s: run(s, j), sim, unroll=unroll)

    def masked(s, j):
        return jax.tree.map(lambda n, o: jnp.where(j < periods, n, o), run(s, j), s)

    if not schedule.masked_scan:
        return jax.lax.fori_loop(0, schedule.k_max, lambda j, s: masked(s, j), sim, unroll=unroll)
    sim, _ = jax.lax.scan(
        lambda s, j: (masked(s, j), None), sim, jnp.arange(schedule.k_max), unroll=unroll
    )
    return sim
