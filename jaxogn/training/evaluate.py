"""Evaluation protocols: the paper's (every target x ``trials`` episodes, in parallel:
SR, SPL, DTS) for the OGN env, and episodic return for any other protocol env.

All episodes of one policy run as one ``vmap`` inside a ``lax.scan`` over agent steps,
for a fixed horizon that covers the 60 s limit at the shortest reaction time; an
episode that ended is frozen (its state, return and metrics stop changing). Trials of
a target differ by the env key (the random reaction time, and the episode draws of
the task variants: obstacles, wind, ...).

The trainer reaches either through an ``Evaluation`` (``NavigationEvaluation``,
``ReturnEvaluation``): ``run`` is pure and jittable (one seed's policy), ``summarise``
gives the metrics.jsonl fields, ``arrays`` the extra arrays of ``eval/step_N.npz``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from jaxogn import env
from jaxogn.env import EnvParams
from jaxogn.envs.protocol import ActionSpec, Env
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


#: A headline metric: (summary field, label, format), printed after an evaluation.
Headline = tuple[str, str, str]


class Evaluation(Protocol):
    """The evaluation hook of an env (see the module docstring).

    Attributes:
        headline: the summary fields printed after an evaluation, in order.
    """

    headline: tuple[Headline, ...]

    def run(self, params, policy: Callable, key, episodes: int) -> dict: ...
    def summarise(self, result: dict, params) -> dict[str, np.ndarray]: ...
    def arrays(self, params) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True)
class NavigationEvaluation:
    """The paper's protocol on the OGN env: ``run_episodes`` (``episodes`` trials per
    target), ``summarise`` (SR, SPL, DTS, return), the targets and start in the npz."""

    headline: ClassVar[tuple[Headline, ...]] = (
        ("sr", "SR", ".2f"),
        ("spl", "SPL", ".2f"),
        ("dts", "DTS", ".3f"),
        ("return", "return", ".1f"),
    )

    def run(self, params: EnvParams, policy: Callable, key, episodes: int) -> dict:
        return run_episodes(params, policy, key, episodes)

    def summarise(self, result: dict, params: EnvParams) -> dict[str, np.ndarray]:
        return summarise(result, params)

    def arrays(self, params: EnvParams) -> dict[str, np.ndarray]:
        task = params.task
        return {"targets": np.asarray(task.targets), "start": np.asarray(task.start_pos)}


def episode_returns(env: Env, params, policy: Callable, key, episodes: int, horizon: int) -> dict:
    """Roll out ``policy`` on ``episodes`` episodes of a protocol env in parallel.

    Args:
        env, params: the env (``jaxogn.envs.protocol``) and its params.
        policy: ``(obs (E, obs_dim), key) -> actions (E, ...)`` in the agent's action
            space (a fresh key per step; a deterministic policy ignores it).
        key: PRNG key (initial states, env noise, the policy's keys).  horizon: agent
            steps run, at least the env's episode limit: each episode counts until it
            first ends.

    Returns:
        ``return`` (episodes,) float32 and ``length`` (episodes,) int32 of each
        episode's first ``horizon`` steps.
    """
    k_reset, k_steps = jax.random.split(key)
    obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, episodes), params)
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(carry, key_t):
        obs, state, done, ret, length = carry
        k_policy, k_env = jax.random.split(key_t)
        obs, state, reward, term, trunc, _ = step(
            jax.random.split(k_env, episodes), state, policy(obs, k_policy), params
        )
        active = ~done
        ret = ret + jnp.where(active, reward, 0.0)
        length = length + active.astype(jnp.int32)
        return (obs, state, done | term | trunc, ret, length), None

    zeros = jnp.zeros(episodes, bool), jnp.zeros(episodes), jnp.zeros(episodes, jnp.int32)
    carry, _ = jax.lax.scan(body, (obs, state, *zeros), jax.random.split(k_steps, horizon))
    return {"return": carry[3], "length": carry[4]}


def random_policy(action: ActionSpec) -> Callable:
    """The uniform random policy of an action space, ``(obs, key) -> actions`` for
    ``episode_returns``: uniform in the agent's [-1, 1] box, or uniform indices (the
    baseline a learner must beat, and the trainer's actions before learning starts)."""

    def policy(obs, key):
        n = obs.shape[0]
        if action.discrete:
            return jax.random.randint(key, (n,), 0, action.dim)
        return jax.random.uniform(key, (n, action.dim), minval=-1.0, maxval=1.0)

    return policy


@dataclass(frozen=True, eq=False)
class ReturnEvaluation:
    """Episodic return on any protocol env: ``episodes`` deterministic-policy episodes
    per seed from random initial states (``episode_returns``), their mean return and
    length.

    Attributes:
        env: the protocol env.  horizon: agent steps per evaluation (its episode limit).
    """

    env: Any
    horizon: int
    headline: ClassVar[tuple[Headline, ...]] = (
        ("return", "return", ".1f"),
        ("length", "length", ".0f"),
    )

    def run(self, params, policy: Callable, key, episodes: int) -> dict:
        """``episodes`` episodes of ``policy``, ``obs -> actions`` (deterministic)."""
        act = lambda obs, _: policy(obs)
        return episode_returns(self.env, params, act, key, episodes, self.horizon)

    def summarise(self, result: dict, params) -> dict[str, np.ndarray]:
        """``return`` and ``length`` (...,), means over the last (episode) axis."""
        return {
            "return": np.asarray(jnp.mean(result["return"], axis=-1)),
            "length": np.asarray(jnp.mean(result["length"].astype(jnp.float32), axis=-1)),
        }

    def arrays(self, params) -> dict[str, np.ndarray]:
        return {}
