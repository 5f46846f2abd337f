"""The Crazyflie firmware's cascaded PID in "hover setpoint" mode, in pure JAX.

Written from the published structure and gains of the firmware's PID controller
(position/velocity loops at 100 Hz, attitude and rate loops at 500 Hz, legacy quad-X
mixing); no firmware code is used. Internally the loops work in the firmware's
units (deg, deg/s, PWM counts); the public inputs are SI.

Setpoint (``command``, shape (4,)): body-frame (yaw-aligned) ``vx, vy`` in m/s, world
``vz`` in m/s and yaw rate in rad/s. The altitude setpoint integrates ``vz`` every
physics step; the yaw setpoint integrates the yaw rate every physics step.

Sign conventions (ours, see ``dynamics``): a positive pitch setpoint lowers the nose
and accelerates forward; a negative roll setpoint lowers the left side and
accelerates left; a positive yaw output spins the CW motors M1, M3 faster, which
turns the body counter-clockwise.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxogn.sim.dynamics import RigidBody, quat_to_euler
from jaxogn.sim.vehicle import PWM_MAX
from jaxogn.validation import require_nonnegative, require_positive

INT16_MAX = 32767.0


@struct.dataclass
class Gains:
    """One PID loop: ``kp, ki, kd``, integral clamp ``i_limit`` and output clamp
    ``out_limit`` (``inf`` = unclamped), in the loop's own units."""

    kp: float
    ki: float
    kd: float
    i_limit: float
    out_limit: float = float("inf")

    def __post_init__(self):
        for name in ("kp", "ki", "kd"):
            require_nonnegative(f"Gains.{name}", getattr(self, name))
        require_positive("Gains.i_limit", self.i_limit)
        require_positive("Gains.out_limit", self.out_limit)


@struct.dataclass
class PIDParams:
    """Gains and limits of the cascade (firmware defaults).

    Attributes:
        pos_z: z position (m) -> vz setpoint (m/s).
        vel_xy: body vx, vy (m/s) -> pitch, roll setpoint (deg).
        vel_z: vz (m/s) -> thrust (x ``thrust_scale`` + ``thrust_base``, PWM).
        att_rp: roll, pitch (deg) -> roll, pitch rate setpoint (deg/s).
        att_yaw: yaw (deg) -> yaw rate setpoint (deg/s).
        rate_rp: roll, pitch rate (deg/s) -> PWM.
        rate_yaw: yaw rate (deg/s) -> PWM.
        rp_limit: roll/pitch setpoint clamp after the velocity loop, deg.
        thrust_base, thrust_min, thrust_scale: PWM.
        outer_every: physics steps per position/velocity loop update (static).
    """

    pos_z: Gains = Gains(2.0, 0.5, 0.0, 5000.0, 1.1)
    vel_xy: Gains = Gains(25.0, 1.0, 0.0, 5000.0, 22.0)
    vel_z: Gains = Gains(25.0, 15.0, 0.0, 5000.0, INT16_MAX / 1000.0)
    att_rp: Gains = Gains(6.0, 3.0, 0.0, 20.0)
    att_yaw: Gains = Gains(6.0, 1.0, 0.35, 360.0)
    rate_rp: Gains = Gains(250.0, 500.0, 2.5, 33.3, INT16_MAX)
    rate_yaw: Gains = Gains(120.0, 16.7, 0.0, 166.7, INT16_MAX)
    rp_limit: float = 20.0
    thrust_base: float = 36000.0
    thrust_min: float = 20000.0
    thrust_scale: float = 1000.0
    outer_every: int = struct.field(pytree_node=False, default=5)

    def __post_init__(self):
        require_positive("PIDParams.rp_limit", self.rp_limit)
        require_positive("PIDParams.thrust_scale", self.thrust_scale)
        if not (isinstance(self.outer_every, int) and self.outer_every >= 1):
            raise ValueError(f"PIDParams.outer_every must be an int >= 1, got {self.outer_every!r}")


@struct.dataclass
class LoopState:
    """Integral and previous measurement of one loop (or a pair of loops)."""

    integ: jnp.ndarray
    prev: jnp.ndarray


@struct.dataclass
class PIDState:
    """Controller memory.

    Attributes:
        pos_z, vel_xy, vel_z, att_rp, att_yaw, rate_rp, rate_yaw: loop states.
        att_sp: held (roll, pitch) setpoint from the 100 Hz loop, deg, (2,).
        thrust: held base thrust from the 100 Hz loop, PWM.
        z_sp: altitude setpoint, m.  yaw_sp: yaw setpoint, deg.
        tick: physics steps since reset (gates the 100 Hz loops), int32.
    """

    pos_z: LoopState
    vel_xy: LoopState
    vel_z: LoopState
    att_rp: LoopState
    att_yaw: LoopState
    rate_rp: LoopState
    rate_yaw: LoopState
    att_sp: jnp.ndarray
    thrust: jnp.ndarray
    z_sp: jnp.ndarray
    yaw_sp: jnp.ndarray
    tick: jnp.ndarray


def wrap_deg(angle):
    """Wrap degrees to [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


def _measure(body: RigidBody) -> dict:
    """Quantities the loops read, in firmware units."""
    roll, pitch, yaw = jnp.rad2deg(quat_to_euler(body.quat))
    c, s = jnp.cos(jnp.deg2rad(yaw)), jnp.sin(jnp.deg2rad(yaw))
    vx, vy, vz = body.vel
    return {
        "z": body.pos[2],
        "vel_xy": jnp.stack([c * vx + s * vy, -s * vx + c * vy]),
        "vz": vz,
        "att_rp": jnp.stack([roll, pitch]),
        "yaw": yaw,
        "rate_rp": jnp.rad2deg(body.omega[:2]),
        "rate_yaw": jnp.rad2deg(body.omega[2]),
    }


def _loop(gains: Gains, state: LoopState, error, measured, dt, meas_delta=None):
    """One PID update; derivative on the measurement, integral and output clamped."""
    integ = jnp.clip(state.integ + error * dt, -gains.i_limit, gains.i_limit)
    delta = measured - state.prev if meas_delta is None else meas_delta
    out = gains.kp * error + gains.ki * integ - gains.kd * delta / dt
    return jnp.clip(out, -gains.out_limit, gains.out_limit), LoopState(integ, measured)


def pid_reset(params: PIDParams, body: RigidBody) -> PIDState:
    """Fresh controller state for a vehicle in ``body`` (integrals zero, setpoints held
    at the current altitude and heading)."""
    m = _measure(body)
    zero, zero2 = jnp.zeros(()), jnp.zeros(2)
    return PIDState(
        pos_z=LoopState(zero, m["z"]),
        vel_xy=LoopState(zero2, m["vel_xy"]),
        vel_z=LoopState(zero, m["vz"]),
        att_rp=LoopState(zero2, m["att_rp"]),
        att_yaw=LoopState(zero, m["yaw"]),
        rate_rp=LoopState(zero2, m["rate_rp"]),
        rate_yaw=LoopState(zero, m["rate_yaw"]),
        att_sp=zero2,
        thrust=jnp.asarray(params.thrust_base, jnp.float32),
        z_sp=m["z"],
        yaw_sp=m["yaw"],
        tick=jnp.zeros((), jnp.int32),
    )


def _outer(params: PIDParams, state: PIDState, command, m, dt_outer):
    """The 100 Hz position/velocity loops: (att_sp (2,), thrust, loop states)."""
    vz_sp, pos_z = _loop(params.pos_z, state.pos_z, state.z_sp - m["z"], m["z"], dt_outer)
    vxy, vel_xy = _loop(
        params.vel_xy, state.vel_xy, command[:2] - m["vel_xy"], m["vel_xy"], dt_outer
    )
    att_sp = jnp.clip(jnp.stack([-vxy[1], vxy[0]]), -params.rp_limit, params.rp_limit)
    raw, vel_z = _loop(params.vel_z, state.vel_z, vz_sp - m["vz"], m["vz"], dt_outer)
    thrust = jnp.clip(
        jnp.maximum(raw * params.thrust_scale + params.thrust_base, params.thrust_min), 0.0, PWM_MAX
    )
    return att_sp, thrust, pos_z, vel_xy, vel_z


def mix(thrust, roll, pitch, yaw) -> jnp.ndarray:
    """Legacy quad-X mixing of PWM-unit commands into four motor PWMs (4,).

    ``roll`` > 0 lowers the right side, ``pitch`` > 0 lowers the nose, ``yaw`` > 0
    turns counter-clockwise. Saturation above 65535 is taken off all four motors.
    """
    r, p = roll / 2.0, -pitch / 2.0
    motors = jnp.stack(
        [thrust - r + p + yaw, thrust - r - p - yaw, thrust + r - p + yaw, thrust + r + p - yaw]
    )
    peak = jnp.maximum(jnp.maximum(motors[0], motors[1]), jnp.maximum(motors[2], motors[3]))
    motors = motors - jnp.maximum(peak - PWM_MAX, 0.0)
    return jnp.clip(motors, 0.0, PWM_MAX)


def pid_step(params: PIDParams, state: PIDState, command, body: RigidBody, dt):
    """One 500 Hz controller tick.

    Args:
        params: gains.  state: controller memory.
        command: (vx_body m/s, vy_body m/s, vz m/s, yaw_rate rad/s), shape (4,).
        body: the measured vehicle state.  dt: physics step, s.

    Returns:
        (new state, motor PWM commands (4,) in [0, 65535]).
    """
    m = _measure(body)
    z_sp = state.z_sp + command[2] * dt
    state = state.replace(z_sp=z_sp)
    do_outer = state.tick % params.outer_every == 0
    outer = _outer(params, state, command, m, dt * params.outer_every)
    held = (state.att_sp, state.thrust, state.pos_z, state.vel_xy, state.vel_z)
    att_sp, thrust, pos_z, vel_xy, vel_z = jax.tree.map(
        lambda new, old: jnp.where(do_outer, new, old), outer, held
    )

    yaw_sp = wrap_deg(state.yaw_sp + jnp.rad2deg(command[3]) * dt)
    rate_sp_rp, att_rp = _loop(params.att_rp, state.att_rp, att_sp - m["att_rp"], m["att_rp"], dt)
    yaw_err = wrap_deg(yaw_sp - m["yaw"])
    rate_sp_yaw, att_yaw = _loop(
        params.att_yaw,
        state.att_yaw,
        yaw_err,
        m["yaw"],
        dt,
        wrap_deg(m["yaw"] - state.att_yaw.prev),
    )
    out_rp, rate_rp = _loop(
        params.rate_rp, state.rate_rp, rate_sp_rp - m["rate_rp"], m["rate_rp"], dt
    )
    out_yaw, rate_yaw = _loop(
        params.rate_yaw, state.rate_yaw, rate_sp_yaw - m["rate_yaw"], m["rate_yaw"], dt
    )
    pwm = mix(thrust, out_rp[0], out_rp[1], out_yaw)
    new_state = PIDState(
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
    return new_state, pwm
