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
from jaxogn.protocol import AUTHORS_EVAL_STEPS
from jaxogn.training import metrics

EPISODE_FIELDS = ("return", "length", "success", "final_distance", "path_length", "cause")


def horizon(params: EnvParams) -> int:
    """Agent steps that cover ``episode_time`` at the shortest reaction time."""
    return math.ceil(params.task.episode_time / (params.k_min * params.control_period) - 1e-6)


def run_episodes(
    params: EnvParams, policy: Callable, key, trials: int, cap: int = AUTHORS_EVAL_STEPS
) -> dict:
    """Roll out ``policy`` on every target ``trials`` times.

    Args:
        params: env params (static config must be concrete).
        policy: ``obs (E, obs_dim) -> actions (E, ...)``, deterministic.
        key: PRNG key for the env (reaction times, variant draws).  trials: episodes
            per target.  cap: agent steps of the capped view (``cap_return``,
            ``cap_distance``; see ``capped``).

    Returns:
        dict of arrays with leading shape (num_targets, trials): ``return``, ``length``,
        ``success``, ``final_distance``, ``path_length``, ``cause``, and the return and
        distance after ``cap`` steps (or at the end, if sooner) ``cap_return``,
        ``cap_distance``; per step ``positions`` (..., T, 3), ``yaw`` (..., T),
        ``valid`` (..., T); with obstacles ``obstacles`` (..., count, 3), the
        episode's cylinders (x, y, radius) m.
    """
    targets = jnp.asarray(params.task.targets)
    n_targets = targets.shape[0]
    n = n_targets * trials
    index = jnp.repeat(jnp.arange(n_targets), trials)
    reset_keys = jax.random.split(jax.random.fold_in(key, 1), n)
    obs, state = jax.vmap(env.reset_to_target, in_axes=(None, 0, 0))(params, index, reset_keys)
    start = state.sim.body.pos
    step = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def body(carry, xs):
        key_t, t = xs
        obs, state, done, ret, length, cause, success, dist, cap_ret, cap_dist = carry
        next_obs, next_state, reward, term, trunc, info = step(
            jax.random.split(key_t, n), state, policy(obs), params
        )
        active = ~done
        ended = active & (term | trunc)
        before_cap = active & (t < cap)
        carry = (
            jnp.where(active[:, None], next_obs, obs),
            jax.tree.map(lambda a, b: jnp.where(_bcast(active, a), a, b), next_state, state),
            done | ended,
            ret + jnp.where(active, reward, 0.0),
            length + active.astype(jnp.int32),
            jnp.where(ended, info["cause"], cause),
            jnp.where(ended, info["success"], success),
            jnp.where(active, info["distance"], dist),
            cap_ret + jnp.where(before_cap, reward, 0.0),
            jnp.where(before_cap, info["distance"], cap_dist),
        )
        return carry, (info["position"], info["yaw"], active)

    zeros_f, zeros_i = jnp.zeros(n), jnp.zeros(n, jnp.int32)
    start_dist = jnp.linalg.norm(targets[index] - start, axis=-1)
    init = (
        obs,
        state,
        jnp.zeros(n, bool),
        zeros_f,
        zeros_i,
        zeros_i,
        jnp.zeros(n, bool),
        start_dist,
        zeros_f,
        start_dist,
    )
    steps = horizon(params)
    carry, (positions, yaw, valid) = jax.lax.scan(
        body, init, (jax.random.split(key, steps), jnp.arange(steps))
    )
    _, _, _, ret, length, cause, success, dist, cap_ret, cap_dist = carry
    positions, yaw, valid = (jnp.moveaxis(x, 0, 1) for x in (positions, yaw, valid))
    out = {
        "return": ret,
        "length": length,
        "success": success,
        "final_distance": dist,
        "path_length": metrics.path_length(start, positions, valid),
        "cause": cause,
        "cap_return": cap_ret,
        "cap_distance": cap_dist,
        "positions": positions,
        "yaw": yaw,
        "valid": valid,
    }
    if state.variant.obstacles is not None:
        out["obstacles"] = state.variant.obstacles
    return jax.tree.map(lambda x: x.reshape((n_targets, trials) + x.shape[1:]), out)


def _bcast(mask, like):
    return mask.reshape(mask.shape + (1,) * (like.ndim - 1))


def capped(result: dict, cap: int) -> dict:
    """``run_episodes``' result as a rollout of ``cap`` agent steps (the one its
    ``cap_*`` arrays were recorded for) would score it: an episode longer than ``cap``
    is not reached (no success, cause 'time_limit', its return and distance after
    ``cap`` steps); shorter ones are unchanged. Per-step arrays stay whole."""
    cut = result["length"] > cap
    return {
        **result,
        "length": jnp.minimum(result["length"], cap),
        "success": result["success"] & ~cut,
        "cause": jnp.where(cut, env.CAUSE["time_limit"], result["cause"]),
        "return": result["cap_return"],
        "final_distance": result["cap_distance"],
    }


def summarise(result: dict, params: EnvParams) -> dict[str, np.ndarray]:
    """SR, SPL, DTS and mean return, overall and per target.

    ``result`` arrays have leading shape (..., num_targets, trials) (e.g. a seed
    axis first); returns arrays of shape (...,) for ``sr, spl, dts, return`` and
    (..., num_targets) for ``*_per_target``. SPL needs the path of successes only, so a
    ``capped`` result scores it exactly.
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
    target), ``summarise`` (SR, SPL, DTS, return), the targets and start in the npz.

    Attributes:
        max_steps: the protocol's cap on an episode's agent steps (the authors'
            ``--eval-steps``; None: the whole episode time). The summary also holds the
            view at the cap (``max_steps``, else the authors' ``AUTHORS_EVAL_STEPS``) as
            ``cap_sr``, ``cap_spl``, ``cap_dts``, ``cap_return`` and ``cap_steps``,
            from the same episodes.
    """

    max_steps: int | None = None
    headline: ClassVar[tuple[Headline, ...]] = (
        ("sr", "SR", ".2f"),
        ("spl", "SPL", ".2f"),
        ("dts", "DTS", ".3f"),
        ("return", "return", ".1f"),
    )

    @property
    def cap(self) -> int:
        """Agent steps of the capped view."""
        return AUTHORS_EVAL_STEPS if self.max_steps is None else self.max_steps

    def run(self, params: EnvParams, policy: Callable, key, episodes: int) -> dict:
        return run_episodes(params, policy, key, episodes, self.cap)

    def summarise(self, result: dict, params: EnvParams) -> dict[str, np.ndarray]:
        at_cap = summarise(capped(result, self.cap), params)
        out = at_cap if self.max_steps is not None else summarise(result, params)
        views = {f"cap_{k}": at_cap[k] for k in ("sr", "spl", "dts", "return")}
        return {**out, **views, "cap_steps": np.full_like(at_cap["sr"], self.cap)}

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
