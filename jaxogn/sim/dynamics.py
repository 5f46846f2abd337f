"""Rigid-body state, attitude maths and the analytic (pure JAX) physics step.

Conventions: world frame z up; body frame x forward, y left, z up. Attitude is a unit
quaternion ``(w, x, y, z)`` rotating body vectors into the world frame (MuJoCo's
convention). Linear velocity is in the world frame, angular velocity in the body
frame (as MuJoCo's free joint). Euler angles are ZYX (yaw, pitch, roll): positive
roll lowers the right side, positive pitch lowers the nose, positive yaw turns
counter-clockwise seen from above.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxogn.sim.vehicle import VehicleParams, body_wrench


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


def quat_mul(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Hamilton product ``a * b`` of (w, x, y, z) quaternions, shape (4,)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return jnp.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_to_rotmat(q: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (body to world)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def euler_to_quat(roll, pitch, yaw) -> jnp.ndarray:
    """Quaternion (4,) of ZYX Euler angles (rad): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = jnp.cos(roll / 2), jnp.sin(roll / 2)
    cp, sp = jnp.cos(pitch / 2), jnp.sin(pitch / 2)
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    return jnp.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_to_euler(q: jnp.ndarray) -> jnp.ndarray:
    """ZYX Euler angles (roll, pitch, yaw), rad, shape (3,); pitch in [-pi/2, pi/2]."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2 * (w * y - x * z), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw])


def quat_integrate(q: jnp.ndarray, omega: jnp.ndarray, dt) -> jnp.ndarray:
    """Rotate ``q`` by the body rate ``omega`` (rad/s) for ``dt`` s (exponential map).

    ``q <- q * exp(omega dt / 2)``, renormalised. Gradient-safe at ``omega = 0``.
    Written with explicit components (no reductions) so that XLA fuses it.
    """
    half = 0.5 * dt * omega
    sq = half[0] * half[0] + half[1] * half[1] + half[2] * half[2]
    safe = jnp.where(sq > 1e-12, sq, 1.0)
    norm = jnp.sqrt(safe)
    # sin(n)/n with its Taylor series near zero (double-where keeps grads finite).
    sinc = jnp.where(sq > 1e-12, jnp.sin(norm) / norm, 1.0 - sq / 6.0)
    cos = jnp.where(sq > 1e-12, jnp.cos(norm), 1.0 - sq / 2.0)
    dq = jnp.concatenate([cos[None], sinc * half])
    out = quat_mul(q, dq)
    return out * jax.lax.rsqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)


def rotate(q: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    """Body-to-world rotation of ``v`` (3,) by the unit quaternion ``q``:
    ``v + 2 w (u x v) + 2 u x (u x v)`` with ``q = (w, u)`` (elementwise only)."""
    u = q[1:]
    t = 2.0 * jnp.cross(u, v)
    return v + q[0] * t + jnp.cross(u, t)


def rotate_inverse(q: jnp.ndarray, v: jnp.ndarray) -> jnp.ndarray:
    """World-to-body rotation of ``v`` (3,) (the conjugate rotation)."""
    return rotate(q * jnp.array([1.0, -1.0, -1.0, -1.0]), v)


def drag_force(params: VehicleParams, quat: jnp.ndarray, vel: jnp.ndarray, wind=None):
    """World-frame linear drag, N, (3,): ``R diag(drag) R^T (v - wind)``, with ``vel``
    and ``wind`` (3,) world m/s (``None``: still air)."""
    air = vel if wind is None else vel - wind
    return rotate(quat, jnp.asarray(params.drag) * rotate_inverse(quat, air))


def accelerations(params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, wind=None):
    """Newton-Euler accelerations of the body under motor ``thrust`` (4,) N in
    ``wind`` (3,) world m/s (``None``: still air).

    Returns:
        (linear acceleration, world frame, m/s^2 (3,);
         angular acceleration, body frame, rad/s^2 (3,)).
    """
    force_b, torque_b = body_wrench(params, thrust)
    gravity = jnp.array([0.0, 0.0, -1.0]) * params.gravity
    lin = (
        rotate(body.quat, force_b) + drag_force(params, body.quat, body.vel, wind)
    ) / params.mass + gravity
    inertia = jnp.asarray(params.inertia)
    gyro = jnp.cross(body.omega, inertia * body.omega)
    ang = (torque_b - gyro) / inertia
    return lin, ang


def analytic_step(
    params: VehicleParams, body: RigidBody, thrust: jnp.ndarray, dt, wind=None
) -> RigidBody:
    """Advance the body by ``dt`` s under motor ``thrust`` (4,) N in ``wind`` (3,)
    world m/s (``None``: still air), semi-implicit Euler.

    Velocities are updated first and positions use the new velocities, as MuJoCo's
    Euler integrator does, so both backends integrate the same way.
    """
    lin, ang = accelerations(params, body, thrust, wind)
    vel = body.vel + dt * lin
    omega = body.omega + dt * ang
    return RigidBody(
        pos=body.pos + dt * vel,
        quat=quat_integrate(body.quat, omega, dt),
        vel=vel,
        omega=omega,
    )
