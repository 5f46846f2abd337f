"""Rigid-body state and the vector forms of the attitude maths and the analytic step.

Conventions: world frame z up; body frame x forward, y left, z up. Attitude is a unit
quaternion ``(w, x, y, z)`` rotating body vectors into the world frame (MuJoCo's
convention). Linear velocity is in the world frame, angular velocity in the body
frame (as MuJoCo's free joint). Euler angles are ZYX (yaw, pitch, roll): positive
roll lowers the right side, positive pitch lowers the nose, positive yaw turns
counter-clockwise seen from above.

The maths is ``jaxogn.sim.physics``; the functions here are its vector forms on (3,)
and (4,) arrays (vmappable) and ``RigidBody``.
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from jaxogn.sim import physics
from jaxogn.sim.physics import (
    drag_force,
    euler_to_quat,
    quat_integrate,
    quat_mul,
    quat_to_euler,
    quat_to_rotmat,
    rotate,
    rotate_inverse,
)
from jaxogn.sim.vehicle import VehicleParams

#: The attitude maths and the drag are ``physics``'s, on (3,) and (4,) arrays here.
__all__ = [
    "RigidBody",
    "accelerations",
    "analytic_step",
    "body_of",
    "drag_force",
    "euler_to_quat",
    "hovering_body",
    "quat_integrate",
    "quat_mul",
    "quat_to_euler",
    "quat_to_rotmat",
    "rigid_body_of",
    "rotate",
    "rotate_inverse",
]


@struct.dataclass
class RigidBody:
    """State of the free rigid body.

    Attributes:
        pos: world position, m, (3,).
        quat: body-to-world unit quaternion (w, x, y, z), (4,).
        vel: world linear velocity, m/s, (3,).
        omega: body angular velocity, rad/s, (3,).
    """

    pos: jnp.ndarray
    quat: jnp.ndarray
    vel: jnp.ndarray
    omega: jnp.ndarray


def hovering_body(pos, yaw=0.0) -> RigidBody:
    """A body at rest at ``pos`` (3,) m with heading ``yaw`` rad."""
    pos = jnp.asarray(pos, jnp.float32)
    return RigidBody(
        pos=pos,
        quat=euler_to_quat(jnp.zeros(()), jnp.zeros(()), jnp.asarray(yaw, jnp.float32)),
        vel=jnp.zeros(3, jnp.float32),
        omega=jnp.zeros(3, jnp.float32),
    )


def body_of(body: RigidBody) -> physics.Body:
    """The component form's container of the same vectors."""
    return physics.Body(pos=body.pos, quat=body.quat, vel=body.vel, omega=body.omega)


def rigid_body_of(body: physics.Body) -> RigidBody:
    """Inverse of ``body_of``."""
    return RigidBody(pos=body.pos, quat=body.quat, vel=body.vel, omega=body.omega)


def accelerations(params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, wind=None):
    """Newton-Euler accelerations of the body under motor ``thrust`` (4,) N in
    ``wind`` (3,) world m/s (``None``: still air).

    Returns:
        (linear acceleration, world frame, m/s^2 (3,);
         angular acceleration, body frame, rad/s^2 (3,)).
    """
    return physics.accelerations(params, body_of(body), thrust, wind)


def analytic_step(
    params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, dt, wind=None
) -> RigidBody:
    """Advance the body by ``dt`` s under motor ``thrust`` (4,) N in ``wind`` (3,)
    world m/s (``None``: still air), semi-implicit Euler.

    Velocities are updated first and positions use the new velocities, as MuJoCo's
    Euler integrator does, so both backends integrate the same way.
    """
    return rigid_body_of(physics.rigid_body_step(params, body_of(body), thrust, dt, wind))
