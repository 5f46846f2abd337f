"""The paper's evaluation protocol: every target x ``trials`` episodes, in parallel.

All episodes of one policy run as one ``vmap`` inside a ``lax.scan`` over agent steps,
for a fixed horizon that covers the 60 s limit at the shortest reaction time; an
episode that ended is frozen (its state, return and metrics stop changing). Trials of
a target differ by the env key (the random reaction time, and the episode draws of
the task variants: obstacles, wind, ...).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxogn import env
from jaxogn.env import EnvParams
from jaxogn.training import metrics

EPISODE_FIELDS = ("return", "length", "success", "final_distance", "path_length", "cause")


def horizon(params: EnvParams) -> int:
    """Agent steps that cover ``episode_time`` at the shortest reaction time."""
    return math.ceil(params.task.episode_time / (params.k_min * params.control_period) - 1e-6)


def run_episodes(params: EnvParams, policy: Callable, key, trials: int) -> dict:
    """Roll out ``policy`` on every target ``trials`` times.

    Args:
        params: env params (static config must be concrete).
        policy: ``obs (E, obs_dim) -> actions (E, ...)``, deterministic.
        key: PRNG key for the env (reaction times, variant draws).  trials: episodes
            per target.

    Returns:
        dict of arrays with leading shape (num_targets, trials): ``return``, ``length``,
        ``success``, ``final_distance``, ``path_length``, ``cause``; and per step
        ``positions`` (..., T, 3), ``yaw`` (..., T), ``valid`` (..., T); with obstacles
        ``obstacles`` (..., count, 3), the episode's cylinders (x, y, radius) m.
    """
    targets = jnp.asarray(params.task.targets)
    n_targets = targets.shape[0]
    n = n_targets * trials
    index = jnp.repeat(jnp.arange(n_targets), trials)
    reset_keys = jax.random.split(jax.random.fold_in(key, 1), n)
    obs, state = jax.vmap(env.reset_to_target, in_axes=(None, 0, 0))(params, index, reset_keys)
    start = state.sim.body.pos
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(carry, key_t):
        obs, state, done, ret, length, cause, success, dist = carry
        next_obs, next_state, reward, term, trunc, info = step(
            jax.random.split(key_t, n), state, policy(obs), params
        )
        active = ~done
        ended = active & (term | trunc)
        carry = (
            jnp.where(active[:, None], next_obs, obs),
            jax.tree.map(lambda a, b: jnp.where(_bcast(active, a), a, b), next_state, state),
            done | ended,
            ret + jnp.where(active, reward, 0.0),
            length + active.astype(jnp.int32),
            jnp.where(ended, info["cause"], cause),
            jnp.where(ended, info["success"], success),
            jnp.where(active, info["distance"], dist),
        )
        return carry, (info["position"], info["yaw"], active)

    zeros_f, zeros_i = jnp.zeros(n), jnp.zeros(n, jnp.int32)
    init = (
        obs,
        state,
        jnp.zeros(n, bool),
        zeros_f,
        zeros_i,
        zeros_i,
        jnp.zeros(n, bool),
        jnp.linalg.norm(targets[index] - start, axis=-1),
    )
    carry, (positions, yaw, valid) = jax.lax.scan(
        body, init, jax.random.split(key, horizon(params))
    )
    _, _, _, ret, length, cause, success, dist = carry
    positions, yaw, valid = (jnp.moveaxis(x, 0, 1) for x in (positions, yaw, valid))
    out = {
        "return": ret,
        "length": length,
        "success": success,
        "final_distance": dist,
        "path_length": metrics.path_length(start, positions, valid),
        "cause": cause,
        "positions": positions,
        "yaw": yaw,
        "valid": valid,
    }
    if state.variant.obstacles is not None:
        out["obstacles"] = state.variant.obstacles
    return jax.tree.map(lambda x: x.reshape((n_targets, trials) + x.shape[1:]), out)


def _bcast(mask, like):
    return mask.reshape(mask.shape + (1,) * (like.ndim - 1))


def summarise(result: dict, params: EnvParams) -> dict[str, np.ndarray]:
    """SR, SPL, DTS and mean return, overall and per target.

    ``result`` arrays have leading shape (..., num_targets, trials) (e.g. a seed
    axis first); returns arrays of shape (...,) for ``sr, spl, dts, return`` and
    (..., num_targets) for ``*_per_target``.
    """
    task = params.task
    targets = jnp.asarray(task.targets)
    start = jnp.asarray(task.start_pos)
    shortest = metrics.shortest_path(start, targets, task.d_goal)[:, None]
    shortest = jnp.broadcast_to(shortest, result["success"].shape)
    per_target = {
        "sr": metrics.success_rate(result["success"], axis=-1),
        "spl": metrics.spl(result["success"], shortest, result["path_length"], axis=-1),
        "dts": metrics.distance_to_success(
            result["final_distance"], task.d_goal, task.d_risk, axis=-1
        ),
        "return": jnp.mean(result["return"], axis=-1),
    }
    out = {name: np.asarray(jnp.mean(v, axis=-1)) for name, v in per_target.items()}
    out.update({f"{name}_per_target": np.asarray(v) for name, v in per_target.items()})
    return out
