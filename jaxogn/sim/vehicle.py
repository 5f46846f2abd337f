"""Crazyflie 2.x vehicle parameters and motor model.

Frames: world z up; body x forward, y left, z up (see ``dynamics``). Motors in the
X configuration, numbered as on the real vehicle:

    M4 (+x, +y) front-left  CCW      M1 (+x, -y) front-right CW
    M3 (-x, +y) rear-left   CW       M2 (-x, -y) rear-right  CCW

A clockwise propeller (seen from above) pushes the body counter-clockwise, so the
yaw torque sign of a motor is +1 for CW (M1, M3) and -1 for CCW (M2, M4).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxogn.sim import physics
from jaxogn.sim.physics import PWM_MAX, motor_lag, pwm_to_thrust
from jaxogn.validation import require_positive

#: The motor model's functions are ``physics``'s (elementwise, so they take (4,) vectors).
__all__ = [
    "MOTOR_SPIN",
    "MOTOR_XY_SIGNS",
    "PWM_MAX",
    "VehicleParams",
    "body_wrench",
    "hover_pwm",
    "motor_lag",
    "motor_positions",
    "pwm_to_thrust",
]

#: Signs (x, y) of each motor position in the body frame, rows M1..M4.
MOTOR_XY_SIGNS = np.array([[1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])
#: Yaw torque sign of each motor (+1 = CW propeller = CCW body torque), M1..M4.
MOTOR_SPIN = np.array([1.0, -1.0, 1.0, -1.0])


@struct.dataclass
class VehicleParams:
    """Physical constants of the vehicle (SI units). All fields are pytree leaves.

    Attributes:
        mass: kg.
        inertia: diagonal of the body inertia tensor, kg m^2, shape (3,).
        arm: centre to motor distance, m (motors at 45 deg, lever ``arm / sqrt(2)``).
        thrust_max: thrust of one motor at PWM 65535, N.
        yaw_coeff: k_M / k_F, yaw torque per newton of thrust, m.
        motor_tau: first-order motor thrust lag time constant, s.
        drag: linear drag coefficients in the body frame, N/(m/s), shape (3,)
            (negative: the force opposes the body-frame velocity).
        gravity: m/s^2 (acts along -z).
    """

    mass: float = 0.027
    inertia: tuple[float, float, float] = (1.6572e-5, 1.6656e-5, 2.9262e-5)
    arm: float = 0.046
    thrust_max: float = 0.12
    yaw_coeff: float = 0.005964552
    motor_tau: float = 0.02
    drag: tuple[float, float, float] = (-0.0147, -0.0147, -0.0128)
    gravity: float = 9.81

    def __post_init__(self):
        require_positive("VehicleParams.mass", self.mass)
        require_positive("VehicleParams.arm", self.arm)
        require_positive("VehicleParams.thrust_max", self.thrust_max)
        require_positive("VehicleParams.motor_tau", self.motor_tau)
        require_positive("VehicleParams.gravity", self.gravity)
        for i, v in enumerate(self.inertia):
            require_positive(f"VehicleParams.inertia[{i}]", v)


def motor_positions(params: VehicleParams) -> jnp.ndarray:
    """Motor positions in the body frame, m, shape (4, 3) (rows M1..M4, z = 0)."""
    lever = params.arm / jnp.sqrt(2.0)
    xy = jnp.asarray(MOTOR_XY_SIGNS) * lever
    return jnp.concatenate([xy, jnp.zeros((4, 1))], axis=1)


def hover_pwm(params: VehicleParams) -> jnp.ndarray:
    """PWM per motor that balances gravity (about 36 160 for the defaults)."""
    return params.mass * params.gravity / 4.0 / params.thrust_max * PWM_MAX


def body_wrench(params: VehicleParams, thrust: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Total body-frame force (N) and torque (N m), each (3,), of the four motor
    thrusts (4,) N (``physics.body_wrench``)."""
    return physics.body_wrench(params, thrust)
