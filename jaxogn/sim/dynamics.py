"""Rigid-body state and the vector forms of the attitude maths and the analytic step.

Conventions: world frame z up; body frame x forward, y left, z up. Attitude is a unit
quaternion ``(w, x, y, z)`` rotating body vectors into the world frame (MuJoCo's
convention). Linear velocity is in the world frame, angular velocity in the body
frame (as MuJoCo's free joint). Euler angles are ZYX (yaw, pitch, roll): positive
roll lowers the right side, positive pitch lowers the nose, positive yaw turns
counter-clockwise seen from above.

The maths is ``jaxogn.sim.physics`` (component form); the functions here take and
return vectors ((3,), (4,) arrays, vmappable) and split them into components.
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import struct

from jaxogn.sim import physics
from jaxogn.sim.physics import split, stack
from jaxogn.sim.vehicle import VehicleParams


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


def components(body: RigidBody) -> physics.Body:
    """The body's vectors (leaves of shape B + (n,)) as component tuples of shape B."""
    return physics.Body(
        pos=split(body.pos, 3),
        quat=split(body.quat, 4),
        vel=split(body.vel, 3),
        omega=split(body.omega, 3),
    )


def vectors(body: physics.Body) -> RigidBody:
    """Inverse of ``components``."""
    return RigidBody(
        pos=stack(body.pos), quat=stack(body.quat), vel=stack(body.vel), omega=stack(body.omega)
    )


def _wind(wind):
    return None if wind is None else split(wind, 3)


def quat_mul(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Hamilton product ``a * b`` of (w, x, y, z) quaternions, shape (4,)."""
    return stack(physics.quat_mul(split(a, 4), split(b, 4)))


def quat_to_rotmat(q: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (body to world)."""
    return jnp.stack([stack(row) for row in physics.quat_to_rotmat(split(q, 4))], axis=-2)


def euler_to_quat(roll, pitch, yaw) -> jnp.ndarray:
    """Quaternion (4,) of ZYX Euler angles (rad): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    return stack(physics.euler_to_quat(roll, pitch, yaw))


def quat_to_euler(q: jnp.ndarray) -> jnp.ndarray:
    """ZYX Euler angles (roll, pitch, yaw), rad, shape (3,); pitch in [-pi/2, pi/2]."""
    return stack(physics.quat_to_euler(split(q, 4)))


def quat_integrate(q: jnp.ndarray, omega: jnp.ndarray, dt) -> jnp.ndarray:
    """Rotate ``q`` by the body rate ``omega`` (rad/s) for ``dt`` s (exponential map):
    ``q <- q * exp(omega dt / 2)``, renormalised; gradient-safe at ``omega = 0``."""
    return stack(physics.quat_integrate(split(q, 4), split(omega, 3), dt))


def rotate(q: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    """Body-to-world rotation of ``v`` (3,) by the unit quaternion ``q``."""
    return stack(physics.rotate(split(q, 4), split(v, 3)))


def rotate_inverse(q: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    """World-to-body rotation of ``v`` (3,) (the conjugate rotation)."""
    return stack(physics.rotate_inverse(split(q, 4), split(v, 3)))


def drag_force(params: VehicleParams, quat: jnp.ndarray, vel: jnp.ndarray, wind=None):
    """World-frame linear drag, N, (3,): ``R diag(drag) R^T (v - wind)``, with ``vel``
    and ``wind`` (3,) world m/s (``None``: still air)."""
    return stack(physics.drag_force(params, split(quat, 4), split(vel, 3), _wind(wind)))


def accelerations(params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, wind=None):
    """Newton-Euler accelerations of the body under motor ``thrust`` (4,) N in
    ``wind`` (3,) world m/s (``None``: still air).

    Returns:
        (linear acceleration, world frame, m/s^2 (3,);
         angular acceleration, body frame, rad/s^2 (3,)).
    """
    lin, ang = physics.accelerations(params, components(body), split(thrust, 4), _wind(wind))
    return stack(lin), stack(ang)


def analytic_step(
    params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, dt, wind=None
) -> RigidBody:
    """Advance the body by ``dt`` s under motor ``thrust`` (4,) N in ``wind`` (3,)
    world m/s (``None``: still air), semi-implicit Euler.

    Velocities are updated first and positions use the new velocities, as MuJoCo's
    Euler integrator does, so both backends integrate the same way.
    """
    new = physics.rigid_body_step(params, components(body), split(thrust, 4), dt, _wind(wind))
    return vectors(new)
