"""One agent step of the analytic physics as a single Pallas kernel.

``env.hold_action`` holds a command for ``k`` control periods of ``substeps`` physics
steps (PID tick, motor lag, rigid body). Written with (3,)/(4,) vectors, XLA turns
every 2 ms physics step into several small kernels, so at one env an agent step is
bound by launch latency. Here the same maths is written in *component form*: the
state of one env is a dict of scalar components (``COMPONENTS``) and every function
uses elementwise operations only (no stack, concatenate, slicing, indexing,
reductions or dots). The same functions then run

* in plain JAX on scalars or arrays of any shape (``hold_action_components``), and
* on (BLOCK,) lane vectors inside one Pallas (Triton on GPU) kernel, one env per
  lane, with the whole ``k_max x substeps`` loop of an agent step in registers
  (``hold_action_pallas``).

The component functions follow the vector-form code (``sim.dynamics``,
``sim.vehicle``, ``pid``, ``task.params.constrain_command``) operation by operation,
so the two agree to float32 round-off: XLA fuses the two programs differently (FMA
contraction), which moves single physics steps by an ulp, and the stiff rate loop
amplifies that over an agent step to ~1e-6 relative (see the tests for the tolerance).

Triton lowering: every primitive used here has a rule in the Pallas Triton backend of
JAX 0.10.2 (``jax/_src/pallas/triton/lowering.py``: sin, cos, sqrt, rsqrt, atan2, asin
and exp as libdevice calls; rem, div, min, max, select_n, integer_pow, comparisons),
so ``arcsin`` (pitch) and the Python-style float modulo of ``pid.wrap_deg``
(``(a + 180) % 360 - 180``: ``rem`` plus a sign fix-up select) are used as in the
vector form, not rewritten; the int32 tick's ``% outer_every`` lowers to ``remsi``.
There is no slicing or concatenation of tensors in the kernel, loops are
``lax.fori_loop`` (``scf.for`` with the 43 components as loop-carried registers), and
blocks are 32 or 128 lanes (powers of two). ``tests/test_pallas_rollout.py`` lowers
the kernel for CUDA on the CPU (to Triton IR, not to PTX).

Env, vehicle, PID and task parameters are baked into the kernel as Python numbers, so
they must be concrete (close over the ``EnvParams``; do not pass it through ``jit`` as
an argument). Under ``vmap`` (any depth) the batch axes are folded into the env axis
of one kernel (``custom_vmap``). The kernel has no autodiff rule: use the pure-JAX
path (``EnvParams.rollout = "jax"``) for gradients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as plt

from jaxogn.pid import LoopState, PIDState, wrap_deg
from jaxogn.sim.dynamics import RigidBody
from jaxogn.sim.vehicle import PWM_MAX
from jaxogn.validation import concrete

if TYPE_CHECKING:  # the env imports this module when its rollout is 'pallas'
    from jaxogn.env import EnvParams, SimState

#: Components of one env's physical state, in kernel argument order: rigid body
#: (position m, quaternion w x y z, world velocity m/s, body rate rad/s), lagged
#: motor thrusts M1..M4 (N), then every PIDState leaf component (firmware units).
BODY_COMPONENTS = (
    "pos_x",
    "pos_y",
    "pos_z",
    "quat_w",
    "quat_x",
    "quat_y",
    "quat_z",
    "vel_x",
    "vel_y",
    "vel_z",
    "omega_x",
    "omega_y",
    "omega_z",
    "motor_1",
    "motor_2",
    "motor_3",
    "motor_4",
)
#: PID loops and whether each holds a pair (roll/pitch or x/y) of loops.
PID_LOOPS = (
    ("pos_z", False),
    ("vel_xy", True),
    ("vel_z", False),
    ("att_rp", True),
    ("att_yaw", False),
    ("rate_rp", True),
    ("rate_yaw", False),
)
PID_COMPONENTS = tuple(
    f"pid_{loop}_{leaf}{suffix}"
    for loop, pair in PID_LOOPS
    for leaf in ("integ", "prev")
    for suffix in (("_0", "_1") if pair else ("",))
) + ("pid_att_sp_0", "pid_att_sp_1", "pid_thrust", "pid_z_sp", "pid_yaw_sp", "pid_tick")
COMPONENTS = BODY_COMPONENTS + PID_COMPONENTS
#: The only integer component (int32); all others are float32.
INT_COMPONENTS = ("pid_tick",)

_SQ_EPS = 1e-12  # quat_integrate's small-angle switch on |omega dt / 2|^2


# ---- state converters ---------------------------------------------------------------------


def pack(sim: SimState) -> dict[str, jnp.ndarray]:
    """Split a ``SimState`` (leaves with any leading batch shape B) into components.

    Returns:
        dict ``COMPONENTS`` -> arrays of shape B (float32; ``pid_tick`` int32).
    """
    body, pid = sim.body, sim.pid
    vectors = (
        (body.pos, ("pos_x", "pos_y", "pos_z")),
        (body.quat, ("quat_w", "quat_x", "quat_y", "quat_z")),
        (body.vel, ("vel_x", "vel_y", "vel_z")),
        (body.omega, ("omega_x", "omega_y", "omega_z")),
        (sim.motor, ("motor_1", "motor_2", "motor_3", "motor_4")),
        (pid.att_sp, ("pid_att_sp_0", "pid_att_sp_1")),
    )
    out = {name: leaf[..., i] for leaf, names in vectors for i, name in enumerate(names)}
    for loop, pair in PID_LOOPS:
        state = getattr(pid, loop)
        for leaf in ("integ", "prev"):
            value = getattr(state, leaf)
            if pair:
                out[f"pid_{loop}_{leaf}_0"] = value[..., 0]
                out[f"pid_{loop}_{leaf}_1"] = value[..., 1]
            else:
                out[f"pid_{loop}_{leaf}"] = value
    out.update(pid_thrust=pid.thrust, pid_z_sp=pid.z_sp, pid_yaw_sp=pid.yaw_sp, pid_tick=pid.tick)
    return {name: out[name] for name in COMPONENTS}


def unpack(c: dict[str, jnp.ndarray], like: SimState) -> SimState:
    """Inverse of ``pack``: components of shape B -> a ``SimState`` (of the type of
    ``like``) with leaves B + (n,)."""

    def vec(*names):
        return jnp.stack([c[n] for n in names], axis=-1)

    def loop(name, pair):
        if pair:
            return LoopState(
                integ=vec(f"pid_{name}_integ_0", f"pid_{name}_integ_1"),
                prev=vec(f"pid_{name}_prev_0", f"pid_{name}_prev_1"),
            )
        return LoopState(integ=c[f"pid_{name}_integ"], prev=c[f"pid_{name}_prev"])

    loops = {name: loop(name, pair) for name, pair in PID_LOOPS}
    return like.replace(
        body=RigidBody(
            pos=vec("pos_x", "pos_y", "pos_z"),
            quat=vec("quat_w", "quat_x", "quat_y", "quat_z"),
            vel=vec("vel_x", "vel_y", "vel_z"),
            omega=vec("omega_x", "omega_y", "omega_z"),
        ),
        motor=vec("motor_1", "motor_2", "motor_3", "motor_4"),
        pid=PIDState(
            **loops,
            att_sp=vec("pid_att_sp_0", "pid_att_sp_1"),
            thrust=c["pid_thrust"],
            z_sp=c["pid_z_sp"],
            yaw_sp=c["pid_yaw_sp"],
            tick=c["pid_tick"],
        ),
    )


# ---- static parameters ----------------------------------------------------------------------


@dataclass(frozen=True)
class Constants:
    """Every parameter the rollout reads, as Python numbers (baked into the kernel).

    Attributes:
        dt: physics step, s.  substeps, k_min, k_max: as in ``EnvParams``.
        mass (kg), inertia (3 diagonal entries, kg m^2), arm (m), thrust_max (N at PWM
            65535), yaw_coeff (m), motor_tau (s), drag (3, N/(m/s)), gravity (m/s^2):
            ``VehicleParams``.
        gains: PID loop name -> (kp, ki, kd, i_limit, out_limit) in the loop's units.
        rp_limit (deg), thrust_base, thrust_min, thrust_scale (PWM), outer_every
            (physics steps): ``PIDParams``.
        area_low, area_high: flight-area corners, m.  constrain: the area constraint.

    Values the vector form derives in the traced program (the motor lever
    ``arm / sqrt(2)``, the motor-lag factor ``1 - exp(-dt / tau)``) are derived in the
    component functions the same way, so that XLA folds them identically.
    """

    dt: float
    substeps: int
    k_min: int
    k_max: int
    mass: float
    inertia: tuple[float, float, float]
    arm: float
    thrust_max: float
    yaw_coeff: float
    motor_tau: float
    drag: tuple[float, float, float]
    gravity: float
    gains: dict[str, tuple[float, float, float, float, float]]
    rp_limit: float
    thrust_base: float
    thrust_min: float
    thrust_scale: float
    outer_every: int
    area_low: tuple[float, float, float]
    area_high: tuple[float, float, float]
    constrain: bool

    @staticmethod
    def of(params: EnvParams) -> Constants:
        """Read ``params``; ``ValueError`` when a needed leaf is traced (not concrete)."""
        if params.backend != "analytic":
            raise ValueError(
                f"the Pallas rollout implements the analytic backend only, got {params.backend!r}"
            )

        def num(name, value):
            arr = concrete(value)
            if arr is None:
                raise ValueError(
                    f"EnvParams.{name} is traced, but the Pallas rollout bakes parameters into "
                    "the kernel as constants: close over concrete EnvParams (do not pass them "
                    "to jit as an argument or vmap over them) or use the pure-JAX path "
                    "(rollout='jax')"
                )
            return arr.tolist()

        v, p, t = params.vehicle, params.pid, params.task
        gains = {}
        for loop, _ in PID_LOOPS:
            g = getattr(p, loop)
            gains[loop] = tuple(
                num(f"pid.{loop}.{f}", getattr(g, f))
                for f in ("kp", "ki", "kd", "i_limit", "out_limit")
            )
        return Constants(
            dt=num("dt", params.dt),
            substeps=params.substeps,
            k_min=params.k_min,
            k_max=params.k_max,
            mass=num("vehicle.mass", v.mass),
            inertia=tuple(num("vehicle.inertia", v.inertia)),
            arm=num("vehicle.arm", v.arm),
            thrust_max=num("vehicle.thrust_max", v.thrust_max),
            yaw_coeff=num("vehicle.yaw_coeff", v.yaw_coeff),
            motor_tau=num("vehicle.motor_tau", v.motor_tau),
            drag=tuple(num("vehicle.drag", v.drag)),
            gravity=num("vehicle.gravity", v.gravity),
            gains=gains,
            rp_limit=num("pid.rp_limit", p.rp_limit),
            thrust_base=num("pid.thrust_base", p.thrust_base),
            thrust_min=num("pid.thrust_min", p.thrust_min),
            thrust_scale=num("pid.thrust_scale", p.thrust_scale),
            outer_every=p.outer_every,
            area_low=tuple(num("task.area_low", t.area_low)),
            area_high=tuple(num("task.area_high", t.area_high)),
            constrain=bool(num("task.constrain_actions", t.constrain_actions)),
        )


# ---- component form of the physics ------------------------------------------------------------
# Vectors are tuples of same-shaped arrays (or scalars); q = (w, x, y, z).


def cross(a, b):
    """``a x b`` of 3-tuples (``jnp.cross``'s operation order)."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def quat_mul(a, b):
    """Hamilton product of (w, x, y, z) 4-tuples (``dynamics.quat_mul``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_to_euler(q):
    """ZYX Euler angles (roll, pitch, yaw), rad, of a 4-tuple quaternion."""
    w, x, y, z = q
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def rotate(q, v):
    """Body-to-world rotation of the 3-tuple ``v`` (``dynamics.rotate``)."""
    u = q[1:]
    t = tuple(2.0 * c for c in cross(u, v))
    ut = cross(u, t)
    return tuple(v[i] + q[0] * t[i] + ut[i] for i in range(3))


def rotate_inverse(q, v):
    """World-to-body rotation of the 3-tuple ``v``."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def quat_integrate(q, omega, dt):
    """``q * exp(omega dt / 2)``, renormalised (``dynamics.quat_integrate``)."""
    half = tuple(0.5 * dt * w for w in omega)
    sq = half[0] * half[0] + half[1] * half[1] + half[2] * half[2]
    big = sq > _SQ_EPS
    norm = jnp.sqrt(jnp.where(big, sq, 1.0))
    sinc = jnp.where(big, jnp.sin(norm) / norm, 1.0 - sq / 6.0)
    cos = jnp.where(big, jnp.cos(norm), 1.0 - sq / 2.0)
    out = quat_mul(q, (cos, sinc * half[0], sinc * half[1], sinc * half[2]))
    scale = jax.lax.rsqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    return tuple(o * scale for o in out)


def analytic_step(k: Constants, pos, quat, vel, omega, thrust):
    """``dynamics.analytic_step`` on tuples: semi-implicit Euler under ``thrust`` (4-tuple, N).

    Returns:
        (pos, quat, vel, omega) tuples after ``k.dt`` s.
    """
    f1, f2, f3, f4 = thrust
    lever = k.arm / jnp.sqrt(2.0)
    zero = 0.0 * f1
    force_b = (zero, zero, f1 + f2 + f3 + f4)
    torque_b = (
        lever * ((f3 - f2) + (f4 - f1)),
        -lever * ((f1 - f2) + (f4 - f3)),
        k.yaw_coeff * ((f1 - f2) + (f3 - f4)),
    )
    vel_b = rotate_inverse(quat, vel)
    drag = rotate(quat, tuple(k.drag[i] * vel_b[i] for i in range(3)))
    thrust_w = rotate(quat, force_b)
    gravity = (0.0 * k.gravity, 0.0 * k.gravity, -1.0 * k.gravity)
    lin = tuple((thrust_w[i] + drag[i]) / k.mass + gravity[i] for i in range(3))
    gyro = cross(omega, tuple(k.inertia[i] * omega[i] for i in range(3)))
    ang = tuple((torque_b[i] - gyro[i]) / k.inertia[i] for i in range(3))
    vel = tuple(vel[i] + k.dt * lin[i] for i in range(3))
    omega = tuple(omega[i] + k.dt * ang[i] for i in range(3))
    pos = tuple(pos[i] + k.dt * vel[i] for i in range(3))
    return pos, quat_integrate(quat, omega, k.dt), vel, omega


def _clip(x, limit):
    """``jnp.clip(x, -limit, limit)``; an infinite limit is the identity (not emitted)."""
    return x if math.isinf(limit) else jnp.clip(x, -limit, limit)


def pid_loop(gains, integ, prev, error, measured, dt, meas_delta=None):
    """One PID update (``pid._loop``): returns (output, new integral, new previous)."""
    kp, ki, kd, i_limit, out_limit = gains
    integ = jnp.clip(integ + error * dt, -i_limit, i_limit)
    delta = measured - prev if meas_delta is None else meas_delta
    out = kp * error + ki * integ - kd * delta / dt
    return _clip(out, out_limit), integ, measured


def mix(thrust, roll, pitch, yaw):
    """Legacy quad-X mixing (``pid.mix``): four motor PWMs in [0, 65535]."""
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


def pid_step(k: Constants, s: dict, command):
    """One 500 Hz controller tick (``pid.pid_step``) on components.

    Args:
        k: constants.  s: state components (body and PID).
        command: (vx_body m/s, vy_body m/s, vz m/s, yaw_rate rad/s) 4-tuple.

    Returns:
        (dict of the new PID components, motor PWM 4-tuple).
    """
    g, dt = k.gains, k.dt
    roll, pitch, yaw = quat_to_euler((s["quat_w"], s["quat_x"], s["quat_y"], s["quat_z"]))
    roll, pitch, yaw = jnp.rad2deg(roll), jnp.rad2deg(pitch), jnp.rad2deg(yaw)
    c, sn = jnp.cos(jnp.deg2rad(yaw)), jnp.sin(jnp.deg2rad(yaw))
    vx, vy, vz = s["vel_x"], s["vel_y"], s["vel_z"]
    vel_b = (c * vx + sn * vy, -sn * vx + c * vy)
    rate_rp = (jnp.rad2deg(s["omega_x"]), jnp.rad2deg(s["omega_y"]))
    rate_yaw = jnp.rad2deg(s["omega_z"])
    z = s["pos_z"]
    new = {}

    z_sp = s["pid_z_sp"] + command[2] * dt
    do_outer = s["pid_tick"] % k.outer_every == 0
    dt_outer = dt * k.outer_every
    vz_sp, pz_i, pz_p = pid_loop(
        g["pos_z"], s["pid_pos_z_integ"], s["pid_pos_z_prev"], z_sp - z, z, dt_outer
    )
    vxy, outer = [], {"pid_pos_z_integ": pz_i, "pid_pos_z_prev": pz_p}
    for i in range(2):
        out, integ, prev = pid_loop(
            g["vel_xy"],
            s[f"pid_vel_xy_integ_{i}"],
            s[f"pid_vel_xy_prev_{i}"],
            command[i] - vel_b[i],
            vel_b[i],
            dt_outer,
        )
        vxy.append(out)
        outer[f"pid_vel_xy_integ_{i}"], outer[f"pid_vel_xy_prev_{i}"] = integ, prev
    outer["pid_att_sp_0"] = jnp.clip(-vxy[1], -k.rp_limit, k.rp_limit)
    outer["pid_att_sp_1"] = jnp.clip(vxy[0], -k.rp_limit, k.rp_limit)
    raw, outer["pid_vel_z_integ"], outer["pid_vel_z_prev"] = pid_loop(
        g["vel_z"], s["pid_vel_z_integ"], s["pid_vel_z_prev"], vz_sp - vz, vz, dt_outer
    )
    outer["pid_thrust"] = jnp.clip(
        jnp.maximum(raw * k.thrust_scale + k.thrust_base, k.thrust_min), 0.0, PWM_MAX
    )
    for name, value in outer.items():
        new[name] = jnp.where(do_outer, value, s[name])

    yaw_sp = wrap_deg(s["pid_yaw_sp"] + jnp.rad2deg(command[3]) * dt)
    rate_sp_rp = []
    for i, measured in enumerate((roll, pitch)):
        out, new[f"pid_att_rp_integ_{i}"], new[f"pid_att_rp_prev_{i}"] = pid_loop(
            g["att_rp"],
            s[f"pid_att_rp_integ_{i}"],
            s[f"pid_att_rp_prev_{i}"],
            new[f"pid_att_sp_{i}"] - measured,
            measured,
            dt,
        )
        rate_sp_rp.append(out)
    rate_sp_yaw, new["pid_att_yaw_integ"], new["pid_att_yaw_prev"] = pid_loop(
        g["att_yaw"],
        s["pid_att_yaw_integ"],
        s["pid_att_yaw_prev"],
        wrap_deg(yaw_sp - yaw),
        yaw,
        dt,
        wrap_deg(yaw - s["pid_att_yaw_prev"]),
    )
    out_rp = []
    for i in range(2):
        out, new[f"pid_rate_rp_integ_{i}"], new[f"pid_rate_rp_prev_{i}"] = pid_loop(
            g["rate_rp"],
            s[f"pid_rate_rp_integ_{i}"],
            s[f"pid_rate_rp_prev_{i}"],
            rate_sp_rp[i] - rate_rp[i],
            rate_rp[i],
            dt,
        )
        out_rp.append(out)
    out_yaw, new["pid_rate_yaw_integ"], new["pid_rate_yaw_prev"] = pid_loop(
        g["rate_yaw"],
        s["pid_rate_yaw_integ"],
        s["pid_rate_yaw_prev"],
        rate_sp_yaw - rate_yaw,
        rate_yaw,
        dt,
    )
    pwm = mix(new["pid_thrust"], out_rp[0], out_rp[1], out_yaw)
    new.update(pid_z_sp=z_sp, pid_yaw_sp=yaw_sp, pid_tick=s["pid_tick"] + 1)
    return new, pwm


def physics_step(k: Constants, s: dict, command) -> dict:
    """One 2 ms physics step (``env.physics_step``): PID tick, motor lag, rigid body."""
    pid, pwm = pid_step(k, s, command)
    alpha = 1.0 - jnp.exp(-k.dt / k.motor_tau)
    motor = tuple(
        s[f"motor_{i + 1}"] + alpha * (pwm[i] / PWM_MAX * k.thrust_max - s[f"motor_{i + 1}"])
        for i in range(4)
    )
    pos, quat, vel, omega = analytic_step(
        k,
        (s["pos_x"], s["pos_y"], s["pos_z"]),
        (s["quat_w"], s["quat_x"], s["quat_y"], s["quat_z"]),
        (s["vel_x"], s["vel_y"], s["vel_z"]),
        (s["omega_x"], s["omega_y"], s["omega_z"]),
        motor,
    )
    body = pos + quat + vel + omega + motor
    return dict(zip(BODY_COMPONENTS, body, strict=True)) | pid


def constrain_command(k: Constants, s: dict, command):
    """The area constraint (``task.params.constrain_command``) on components: zero each
    world velocity component that would carry the vehicle further outside.

    Returns:
        the constrained command 4-tuple (vx_body, vy_body, vz m/s, yaw rate rad/s).
    """
    if not k.constrain:
        return tuple(command)
    yaw = quat_to_euler((s["quat_w"], s["quat_x"], s["quat_y"], s["quat_z"]))[2]
    c, sn = jnp.cos(yaw), jnp.sin(yaw)
    world = (c * command[0] - sn * command[1], sn * command[0] + c * command[1], command[2])
    pos = (s["pos_x"], s["pos_y"], s["pos_z"])
    world = tuple(
        jnp.where(
            ((pos[i] > k.area_high[i]) & (world[i] > 0))
            | ((pos[i] < k.area_low[i]) & (world[i] < 0)),
            0.0,
            world[i],
        )
        for i in range(3)
    )
    return (c * world[0] + sn * world[1], -sn * world[0] + c * world[1], world[2], command[3])


def hold_action_components(k: Constants, s: dict, command, periods) -> dict:
    """``env.hold_action`` on components: ``k_max`` control periods (area constraint,
    then ``substeps`` physics steps), periods ``>= periods`` masked to no-ops (no mask
    when ``k_min == k_max``). Loops are ``lax.fori_loop`` (no unrolling).

    Args:
        k: constants.  s: ``COMPONENTS`` -> arrays of one shape B (or scalars).
        command: 4-tuple of arrays B (vx_body, vy_body, vz m/s, yaw rate rad/s).
        periods: int32 array B (or scalar), control periods to hold.

    Returns:
        the components after the agent step.
    """

    def period(j, s):
        cmd = constrain_command(k, s, command)
        new = jax.lax.fori_loop(0, k.substeps, lambda _, x: physics_step(k, x, cmd), s)
        if k.k_min == k.k_max:
            return new
        active = j < periods
        return {name: jnp.where(active, new[name], s[name]) for name in COMPONENTS}

    return jax.lax.fori_loop(0, k.k_max, period, s)


# ---- the Pallas kernel ---------------------------------------------------------------------


def block_size(n: int) -> int:
    """Lanes per kernel program for ``n`` envs: one warp (32) up to 8 192 envs, then 128."""
    return 32 if n <= 8192 else 128


def _pallas_rollout(k: Constants, interpret: bool, flat: tuple) -> tuple:
    """One ``pallas_call`` over envs: ``flat`` = components, then 4 command components,
    then periods, each of shape (N,). Returns the new components, each (N,)."""
    n = flat[0].shape[0]
    block = block_size(n)
    padded = -(-n // block) * block
    if padded != n:
        flat = tuple(jnp.pad(x, (0, padded - n), mode="edge") for x in flat)
    count = len(COMPONENTS)

    def kernel(*refs):
        ins, outs = refs[: len(flat)], refs[len(flat) :]
        values = [r[...] for r in ins]
        state = dict(zip(COMPONENTS, values[:count], strict=True))
        new = hold_action_components(k, state, tuple(values[count : count + 4]), values[-1])
        for name, ref in zip(COMPONENTS, outs, strict=True):
            ref[...] = new[name]

    spec = pl.BlockSpec((block,), lambda i: (i,))
    out = pl.pallas_call(
        kernel,
        out_shape=tuple(jax.ShapeDtypeStruct((padded,), x.dtype) for x in flat[:count]),
        grid=(padded // block,),
        in_specs=[spec] * len(flat),
        out_specs=tuple([spec] * count),
        interpret=interpret,
        compiler_params=plt.CompilerParams(num_warps=block // 32, num_stages=1),
        name="hold_action",
    )(*flat)
    return tuple(x[:n] for x in out)


def _rollout(k: Constants, interpret: bool):
    """``flat -> new components`` for leaves of any common shape B, one kernel for all
    envs; under ``vmap`` the batch axes are folded into the env axis (``custom_vmap``)
    instead of becoming a grid axis of one-env programs."""

    @jax.custom_batching.custom_vmap
    def run(flat):
        shape = flat[0].shape
        out = _pallas_rollout(k, interpret, tuple(x.reshape(-1) for x in flat))
        return tuple(x.reshape(shape) for x in out)

    @run.def_vmap
    def run_batched(axis_size, in_batched, flat):
        flat = tuple(
            x if batched else jnp.broadcast_to(x, (axis_size, *x.shape))
            for x, batched in zip(flat, in_batched[0], strict=True)
        )
        out = run(flat)
        return out, tuple(True for _ in out)

    return run


def hold_action_pallas(
    params: EnvParams, sim: SimState, command, k, *, interpret: bool | None = None
) -> SimState:
    """``env.hold_action(params, sim, command, k)`` as one Pallas kernel.

    Args:
        params: env params with concrete leaves (analytic backend).
        sim: state with leaves of leading batch shape B (B = () for one env, (N,) for
            N envs), e.g. ``body.pos`` B + (3,).
        command: B + (4,) PID command (vx_body, vy_body, vz m/s, yaw rate rad/s).
        k: int, B: control periods to hold (``k_min <= k <= k_max``; unused when
            ``k_min == k_max``).
        interpret: run the kernel in Pallas interpret mode; ``None`` = on the CPU only.

    Returns:
        the ``SimState`` after the agent step, leaves shaped as in ``sim``.

    Raises:
        ValueError: a needed ``params`` leaf is traced, or the backend is not analytic.
    """
    consts = Constants.of(params)
    interpret = jax.default_backend() == "cpu" if interpret is None else interpret
    comps = pack(sim)
    batch = comps["pos_x"].shape
    command = jnp.asarray(command, jnp.float32)
    cmd = tuple(jnp.broadcast_to(command[..., i], batch) for i in range(4))
    periods = jnp.broadcast_to(jnp.asarray(k, jnp.int32), batch)
    flat = tuple(comps[name] for name in COMPONENTS) + cmd + (periods,)
    out = _rollout(consts, bool(interpret))(flat)
    return unpack(dict(zip(COMPONENTS, out, strict=True)), sim)
