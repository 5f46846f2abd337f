"""Reward terms of the object-goal task (paper, "Sim2real object-goal scenario").

With ``d`` the 3D UAV-target distance, ``D_xy`` the horizontal distance,
``dz = z_T - z``, the bearing ``beta = atan2(y_T - y, x_T - x)`` and the orientation
error ``e = wrap(yaw - beta)``:

    r_dist = -|1 - d / D_g|            r_ori  = -|e| / pi
    r_elev = -|atan2(dz, D_xy) / (pi/2)|
    r_pose = r_dist + r_ori + r_elev   r_vel  = (d_prev - d) / dt_step

Success: ``(1 + r_dist)(1 + r_ori)(1 + r_elev) > success_threshold`` inside the goal
zone ``D_risk <= d < D_g + D_thr / 2`` and inside the flight area.

The authors' env (gym-webots-drone ``reward.py`` 18-66, ``drone_continuous.py``
291-397; ``jaxogn.protocol``) shapes differently (``authors_shaping``), with the
orientation factor ``o = (1 + cos e) / 2`` and the elevation factor
``el = 1 + r_elev``:

    P = -penalty ([outside] + [still outside the goal zone] + [in the risk zone])
    v = clip(dd [|dd| > 1e-4 m] / 0.02 m, -1, 1),  dd = d_prev - d  (m per agent step)
        in the goal zone: v = (1 + r_dist(d_prev)) (1 + r_dist(d)) [moved > 1e-4 m]
    shaping = P if P < 0 else v o el + pose_weight (r_dist + (o - 1) + (el - 1))

and its success test multiplies ``(1 + r_dist) o el`` (``authors_success``).
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxogn.task.params import TaskParams, outside_area
from jaxogn.task.sensors import safe_norm

#: The authors' Crazyflie env: the approach (m per agent step) that saturates r_vel,
#: and the smallest move that counts (gym-webots-drone ``crazyflie.py`` 93-95).
AUTHORS_VEL_SCALE = 0.02
AUTHORS_MIN_MOVE = 1e-4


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
    ori_factor = (1.0 + jnp.cos(yaw - bearing)) / 2.0
    return {
        "distance": dist,
        "r_dist": r_dist,
        "r_ori": r_ori,
        "r_elev": r_elev,
        "ori_factor": ori_factor,
        "pose_product": (1 + r_dist) * (1 + r_ori) * (1 + r_elev),
        "authors_pose_product": (1 + r_dist) * ori_factor * (1 + r_elev),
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
    product = jnp.where(
        jnp.asarray(task.authors_success, bool),
        terms["authors_pose_product"],
        terms["pose_product"],
    )
    goal_pose = (product > task.success_threshold) & in_goal & ~outside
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


def authors_shaping(task: TaskParams, terms: dict, prev_distance, moved, still) -> jnp.ndarray:
    """The authors' per-step reward before the success bonus and failure penalty (see
    the module docstring), from ``reward_terms``' ``terms``, the distance before the
    step ``prev_distance`` m, the move ``moved`` m and whether the step was ``still``
    outside the goal zone (scalars)."""
    penalty = -task.penalty * (
        terms["outside"].astype(jnp.float32)
        + still.astype(jnp.float32)
        + terms["in_risk"].astype(jnp.float32)
    )
    approach = prev_distance - terms["distance"]
    counted = jnp.where(jnp.abs(approach) > AUTHORS_MIN_MOVE, approach, 0.0)
    vel = jnp.clip(counted / AUTHORS_VEL_SCALE, -1.0, 1.0)
    closeness = (1.0 - jnp.abs(1.0 - prev_distance / task.d_goal)) * (1.0 + terms["r_dist"])
    vel = jnp.where(terms["in_goal"], closeness * (moved > AUTHORS_MIN_MOVE), vel)
    o, el = terms["ori_factor"], 1.0 + terms["r_elev"]
    shaping = vel * o * el + task.pose_weight * (terms["r_dist"] + (o - 1.0) + (el - 1.0))
    return jnp.where(penalty < 0, penalty, shaping)
