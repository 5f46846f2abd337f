"""A scripted expert that reads the true target position: a reference upper bound.

It yaws toward the target and flies to the point at the goal distance ``D_g`` on the
target's height, on the line from the target to the UAV, with a proportional
velocity command that slows down on arrival. A moving target's velocity (true, from
``EnvState.variant``) is fed forward, so the expert keeps pace instead of trailing it
by ``speed / gain``.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxogn.env import EnvParams, EnvState
from jaxogn.sim.dynamics import quat_to_euler
from jaxogn.task.reward import wrap_pi
from jaxogn.task.sensors import safe_norm


def expert_action(
    key, state: EnvState, params: EnvParams | None = None, *, gain=1.5, yaw_gain=2.0
) -> jnp.ndarray:
    """Normalised continuous action (4,) in [-1, 1].

    Key first, as a policy beside ``jaxogn.env.step`` (gymnax's order); the expert is
    deterministic and ignores it (``None`` will do). The former order
    ``expert_action(params, state)`` is still accepted.

    Args:
        gain: velocity per metre of position error, 1/s.
        yaw_gain: yaw rate per radian of bearing error, 1/s.
    """
    if isinstance(key, EnvParams):
        params = key
    task = params.task
    pos, target = state.sim.body.pos, state.target
    yaw = quat_to_euler(state.sim.body.quat)[2]
    away = pos[:2] - target[:2]
    r = safe_norm(away)
    direction = jnp.where(r > 1e-6, away / jnp.maximum(r, 1e-6), jnp.array([1.0, 0.0]))
    goal = jnp.concatenate([target[:2] + task.d_goal * direction, target[2:]])
    v_world = gain * (goal - pos)
    if state.variant.target_velocity is not None:
        v_world = v_world + state.variant.target_velocity
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    v_body = jnp.stack([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]])
    bearing = jnp.arctan2(target[1] - pos[1], target[0] - pos[0])
    yaw_rate = yaw_gain * wrap_pi(bearing - yaw)
    command = jnp.concatenate([v_body, v_world[2:], yaw_rate[None]])
    return jnp.clip(command / jnp.asarray(task.action_scale), -1.0, 1.0)
