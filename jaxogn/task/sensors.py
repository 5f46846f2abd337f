"""Observations: the base UAV state, target coordinates (TC) and the six virtual
target sensors (TS). Every component is clipped to [-1, 1].

Virtual target sensors (our definition; the paper gives none). In the yaw-aligned
level frame let ``u`` be the unit vector from the UAV to the target, ``d`` their
distance and ``c = lambda / (lambda + d)`` the target's closeness (``lambda`` =
``TaskParams.sensor_lambda`` = 0.5 m). Sensor ``k`` with boresight ``b_k`` reads
``a_k = c * max(0, b_k . u)`` and reports ``2 a_k - 1``. The boresights are, in order:
back (az 180), left (az +90), right (az -90), front-up (az 0, el +45), front (az 0,
el 0) and front-down (az 0, el -45). Rationale: the max-cosine lobes tell the
direction of the target (which side, above or below the nose), the closeness keeps
the bearing readable everywhere in the arena while giving about 0.7 per metre of
sensitivity near the goal distance, where success needs millimetres.

``TaskParams.normalise_obs`` False (the authors' code's default, ``jaxogn.protocol``)
gives the same components in physical units instead, unclipped: angles in rad, rates
in rad/s, positions in m, velocities in m/s, and each sensor's activation ``a_k`` in
[0, 1].
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from jaxogn.sim.dynamics import RigidBody, quat_to_euler
from jaxogn.task.params import TaskParams, scale_to_area

_S = float(np.sqrt(0.5))
#: Sensor boresights in the yaw-aligned level frame (x fwd, y left, z up), (6, 3).
SENSOR_BORESIGHTS = np.array(
    [
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [_S, 0.0, _S],
        [1.0, 0.0, 0.0],
        [_S, 0.0, -_S],
    ],
    dtype=np.float32,
)
SENSOR_NAMES = ("back", "left", "right", "front_up", "front", "front_down")
OBS_DIMS = {"base": 12, "tc": 16, "ts": 18}


def safe_norm(v, axis=-1):
    """Euclidean norm with a finite gradient at zero."""
    sq = jnp.sum(v * v, axis=axis)
    return jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)


def sensor_activations(task: TaskParams, pos, yaw, target) -> jnp.ndarray:
    """Activations ``a_k`` in [0, 1] of the six sensors, (6,)."""
    delta = target - pos
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    level = jnp.stack([c * delta[0] + s * delta[1], -s * delta[0] + c * delta[1], delta[2]])
    dist = safe_norm(level)
    u = level / jnp.maximum(dist, 1e-9)
    closeness = task.sensor_lambda / (task.sensor_lambda + dist)
    return closeness * jnp.maximum(0.0, jnp.asarray(SENSOR_BORESIGHTS) @ u)


def base_observation(task: TaskParams, body: RigidBody) -> jnp.ndarray:
    """O_base (12,): attitude, body rates, scaled position, world velocity."""
    roll, pitch, yaw = quat_to_euler(body.quat)
    half = jnp.pi / 2
    scale_ang = jnp.array([jnp.pi, half, jnp.pi])
    return jnp.concatenate(
        [
            jnp.stack([roll, pitch, yaw]) / scale_ang,
            body.omega / scale_ang,
            scale_to_area(task, body.pos),
            body.vel,
        ]
    )


def raw_base_observation(body: RigidBody) -> jnp.ndarray:
    """O_base (12,) in physical units: attitude rad, body rates rad/s, position m,
    world velocity m/s."""
    return jnp.concatenate([jnp.stack(quat_to_euler(body.quat)), body.omega, body.pos, body.vel])


def observe(task: TaskParams, body: RigidBody, target, kind: str) -> jnp.ndarray:
    """The agent's observation of ``kind`` ('base', 'tc' or 'ts'): scaled and clipped to
    [-1, 1], or in physical units where ``task.normalise_obs`` is off (it may be traced:
    a per-run switch)."""
    delta = target - body.pos
    eta = jnp.arctan2(delta[1], delta[0])
    yaw = quat_to_euler(body.quat)[2]
    base, raw = base_observation(task, body), raw_base_observation(body)
    if kind == "tc":
        base = jnp.concatenate([base, (eta / jnp.pi)[None], scale_to_area(task, target)])
        raw = jnp.concatenate([raw, eta[None], target])
    elif kind == "ts":
        activations = sensor_activations(task, body.pos, yaw, target)
        base = jnp.concatenate([base, 2.0 * activations - 1.0])
        raw = jnp.concatenate([raw, activations])
    return jnp.where(jnp.asarray(task.normalise_obs, bool), jnp.clip(base, -1.0, 1.0), raw)
