"""Navigation metrics over evaluation episodes (pure array functions).

- SR: fraction of successful episodes.
- SPL (Anderson et al. 2018): mean of ``S_i l_i / max(p_i, l_i)``, with ``l_i`` the
  straight-line distance from the start to the goal sphere (``|start - target| - D_g``)
  and ``p_i`` the 3D path length flown.
- DTS (distance to success): mean distance from the final position to the goal ring,
  ``max(0, d - D_g) + max(0, D_risk - d)`` with ``d = |final position - target|``: an
  episode that ends inside the risk disk (a crash into the target) is as far from
  success as its depth into the disk, not 0.
"""

from __future__ import annotations

import jax.numpy as jnp


def path_length(start, positions, valid):
    """Length of the flown polyline, m.

    Args:
        start: (..., 3) start positions.  positions: (..., T, 3) positions after each
        agent step.  valid: (..., T) True for steps taken before the episode ended.
    """
    points = jnp.concatenate([start[..., None, :], positions], axis=-2)
    seg = jnp.linalg.norm(jnp.diff(points, axis=-2), axis=-1)
    return jnp.sum(jnp.where(valid, seg, 0.0), axis=-1)


def shortest_path(start, target, d_goal):
    """Straight-line distance from the start to the goal sphere, m (>= 0)."""
    return jnp.maximum(jnp.linalg.norm(target - start, axis=-1) - d_goal, 0.0)


def success_rate(success, axis=None):
    return jnp.mean(success.astype(jnp.float32), axis=axis)


def spl(success, shortest, flown, axis=None):
    """Success weighted by path length; all inputs (...,) broadcast together."""
    ratio = jnp.where(success, shortest / jnp.maximum(jnp.maximum(flown, shortest), 1e-9), 0.0)
    return jnp.mean(ratio, axis=axis)


def distance_to_success(final_distance, d_goal, d_risk, axis=None):
    """Mean distance to the goal ring ``[D_risk, D_g]``, m: ``max(0, d - D_g) +
    max(0, D_risk - d)`` per episode (``final_distance`` d, m)."""
    outside = jnp.maximum(final_distance - d_goal, 0.0)
    inside = jnp.maximum(d_risk - final_distance, 0.0)
    return jnp.mean(outside + inside, axis=axis)
