"""The Crazyflie firmware's cascaded PID in "hover setpoint" mode, in pure JAX.

Written from the published structure and gains of the firmware's PID controller
(position/velocity loops at 100 Hz, attitude and rate loops at 500 Hz, legacy quad-X
mixing); no firmware code is used. Internally the loops work in the firmware's
units (deg, deg/s, PWM counts); the public inputs are SI.

Setpoint (``command``, shape (4,)): body-frame (yaw-aligned) ``vx, vy`` in m/s, world
``vz`` in m/s and yaw rate in rad/s. The altitude setpoint integrates ``vz`` every
physics step; the yaw setpoint integrates the yaw rate every physics step.

The controller's maths is ``jaxogn.sim.physics`` (``pid_step``, component form); this
module holds its parameters and memory as vectors and packs them into components.

Sign conventions (ours, see ``dynamics``): a positive pitch setpoint lowers the nose
and accelerates forward; a negative roll setpoint lowers the left side and
accelerates left; a positive yaw output spins the CW motors M1, M3 faster, which
turns the body counter-clockwise.
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from jaxogn.sim import physics
from jaxogn.sim.dynamics import RigidBody, body_of
from jaxogn.sim.physics import wrap_deg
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


__all__ = [
    "Gains",
    "LoopState",
    "PIDParams",
    "PIDState",
    "controller_of",
    "mix",
    "pid_reset",
    "pid_state_of",
    "pid_step",
    "wrap_deg",
]

_LOOPS = ("pos_z", "vel_xy", "vel_z", "att_rp", "att_yaw", "rate_rp", "rate_yaw")
_HELD = ("att_sp", "thrust", "z_sp", "yaw_sp", "tick")


def controller_of(state: PIDState) -> physics.Controller:
    """The component form's container of the same arrays."""
    loops = {name: getattr(state, name) for name in _LOOPS}
    loops = {name: physics.Loop(loop.integ, loop.prev) for name, loop in loops.items()}
    return physics.Controller(**loops, **{name: getattr(state, name) for name in _HELD})


def pid_state_of(c: physics.Controller) -> PIDState:
    """Inverse of ``controller_of``."""
    loops = {name: LoopState(*getattr(c, name)) for name in _LOOPS}
    return PIDState(**loops, **{name: getattr(c, name) for name in _HELD})


def pid_reset(params: PIDParams, body: RigidBody) -> PIDState:
    """Fresh controller state for a vehicle in ``body`` (integrals zero, setpoints held
    at the current altitude and heading)."""
    m = physics.measure(body_of(body))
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


def mix(thrust, roll, pitch, yaw) -> jnp.ndarray:
    """Legacy quad-X mixing of PWM-unit commands into four motor PWMs (4,)
    (``physics.mix``)."""
    return physics.mix(thrust, roll, pitch, yaw)


def pid_step(params: PIDParams, state: PIDState, command, body: RigidBody, dt):
    """One 500 Hz controller tick (``physics.pid_step``).

    Args:
        params: gains.  state: controller memory.
        command: (vx_body m/s, vy_body m/s, vz m/s, yaw_rate rad/s), shape (4,).
        body: the measured vehicle state.  dt: physics step, s.

    Returns:
        (new state, motor PWM commands (4,) in [0, 65535]).
    """
    new, pwm = physics.pid_step(params, controller_of(state), command, body_of(body), dt)
    return pid_state_of(new), pwm
