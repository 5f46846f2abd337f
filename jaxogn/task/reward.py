"""Reward terms of the object-goal task (paper, "Sim2real object-goal scenario").

With ``d`` the 3D UAV-target distance, ``D_xy`` the horizontal distance,
``dz = z_T - z``, the bearing ``beta = atan2(y_T - y, x_T - x)`` and the orientation
error ``e = wrap(yaw - beta)``:

    r_dist = -|1 - d / D_g|            r_ori  = -|e| / pi
    r_elev = -|atan2(dz, D_xy) / (pi/2)|
    r_pose = r_dist + r_ori + r_elev   r_vel  = (d_prev - d) / dt_step

Success: ``(1 + r_dist)(1 + r_ori)(1 + r_elev) > success_threshold`` inside the goal
zone ``D_risk <= d < D_g + D_thr / 2`` and inside the flight area.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxogn.task.params import TaskParams, outside_area
from jaxogn.task.sensors import safe_norm


def wrap_pi(angle):
    """Wrap radians to [-pi, pi)."""
    return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


def pose_terms(task: TaskParams, pos, yaw, target) -> dict:
    """Distance, orientation and elevation terms at one state (scalars)."""
    delta = target - pos
    dist = safe_norm(delta)
    d_xy = safe_norm(delta[:2])
    bearing = jnp.arctan2(delta[1], delta[0])
    r_dist = -jnp.abs(1.0 - dist / task.d_goal)
    r_ori = -jnp.abs(wrap_pi(yaw - bearing)) / jnp.pi
    r_elev = -jnp.abs(jnp.arctan2(delta[2], d_xy) / (jnp.pi / 2))
    return {
        "distance": dist,
        "r_dist": r_dist,
        "r_ori": r_ori,
        "r_elev": r_elev,
        "pose_product": (1 + r_dist) * (1 + r_ori) * (1 + r_elev),
    }


def reward_terms(task: TaskParams, prev_pos, pos, yaw, target, dt_step) -> dict:
    """Every per-step reward term and zone flag after a move ``prev_pos -> pos``.

    The failure penalty (``-penalty`` on a non-success termination) depends on the
    episode's counters and is added by the env; ``r_penalty`` here is the zone part.
    """
    terms = pose_terms(task, pos, yaw, target)
    dist = terms["distance"]
    outside = outside_area(task, pos)
    in_risk = dist < task.d_risk
    in_goal = (dist >= task.d_risk) & (dist < task.goal_outer)
    goal_pose = (terms["pose_product"] > task.success_threshold) & in_goal & ~outside
    terms.update(
        r_pose=terms["r_dist"] + terms["r_ori"] + terms["r_elev"],
        r_vel=(safe_norm(target - prev_pos) - dist) / dt_step,
        r_penalty=-task.penalty * (outside | in_risk).astype(jnp.float32),
        outside=outside,
        in_risk=in_risk,
        in_goal=in_goal,
        goal_pose=goal_pose,
    )
    return terms
