"""The environment protocol the trainer consumes (gymnax style: pure functions, explicit
params, auto-reset), and the auto-reset with episode statistics shared by its adapters.

An ``Env`` is a static object (no arrays; part of the compiled program) with

    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

for ONE env (the trainer ``vmap``s it): ``obs`` (obs_dim,) float32; ``action`` in the
agent's space, (action.dim,) float in [-1, 1] for a continuous ``ActionSpec`` (the env
scales it to its bounds, ``ActionSpec.scale``) or an int in [0, action.dim) for a
discrete one; ``reward`` float32 scalar; ``terminated`` a true end (the TD target does
not bootstrap), ``truncated`` a time limit (it does). ``step`` auto-resets: where the
episode ended, ``obs`` and ``state`` are the next episode's, and ``info`` holds
``final_observation`` (the last observation of the finished episode, the transition's
next observation) and ``episode_return`` (the finished episode's return), plus every
field of ``Env.episode_metrics`` (meaningful where ``terminated | truncated``).

An env evaluated by episodic return (every env but OGN, which has the paper's
protocol) also has ``max_episode_steps``, its episode limit (the evaluation horizon).

``params`` is the env's pytree of parameters (may be traced or vmapped): the OGN env's
``EnvParams``, a gymnax env's ``default_params``, ``None`` for Brax.

The OGN env (``jaxogn.envs.ogn``), gymnax (``jaxogn.envs.gymnax_env``) and Brax
(``jaxogn.envs.brax_env``) implement it; ``jaxogn.training.environments.make_env``
builds one from a ``TrainConfig``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

ACTION_KINDS = ("continuous", "discrete")


class MissingPackage(ImportError):
    """An optional environment package is not installed (one-line reason with the fix)."""


@dataclass(frozen=True)
class ActionSpec:
    """The env's action space as the agent sees it.

    Attributes:
        kind: 'continuous' (the agent acts in [-1, 1]^dim) or 'discrete'.
        dim: continuous action size, or the number of discrete actions.
        low, high: the env's bounds per dimension (continuous; ``dim`` floats each):
            ``scale`` maps the agent's [-1, 1] onto them.
    """

    kind: str
    dim: int
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()

    def __post_init__(self):
        if self.kind not in ACTION_KINDS:
            raise ValueError(f"action kind must be one of {ACTION_KINDS}, got {self.kind!r}")
        if not (isinstance(self.dim, int) and self.dim >= 1):
            raise ValueError(f"action dim must be an int >= 1, got {self.dim!r}")
        bounds = (len(self.low), len(self.high))
        if self.kind == "continuous" and bounds != (self.dim, self.dim):
            raise ValueError(f"continuous actions need {self.dim} low and high bounds")

    @property
    def discrete(self) -> bool:
        return self.kind == "discrete"

    def scale(self, action):
        """The agent's action in the env's units: ``low + (a + 1) / 2 (high - low)``
        for continuous actions (``a`` clipped to [-1, 1]); a discrete index as is."""
        if self.discrete:
            return action
        low, high = jnp.asarray(self.low, jnp.float32), jnp.asarray(self.high, jnp.float32)
        return low + (jnp.clip(action, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


class Env(Protocol):
    """What the trainer needs of an environment (see the module docstring).

    Attributes:
        name: e.g. 'ogn', 'gymnax:Pendulum-v1', 'brax:inverted_pendulum'.
        obs_dim: observation size (observations are flat float32 vectors).
        action: the action space.
        episode_metrics: ``info`` fields the chunk logs average over finished episodes
            ('episode_return' first; the OGN env adds 'episode_success').
    """

    name: str
    obs_dim: int
    action: ActionSpec
    episode_metrics: tuple[str, ...]

    def reset(self, key, params) -> tuple[jnp.ndarray, Any]: ...
    def step(self, key, state, action, params) -> tuple: ...


@struct.dataclass
class AutoResetState:
    """Env state plus the running return and length of the current episode."""

    env: Any
    episode_return: jnp.ndarray
    episode_length: jnp.ndarray


def auto_reset_init(obs, state) -> tuple[jnp.ndarray, AutoResetState]:
    """A fresh episode's (obs, state) with zeroed episode statistics."""
    return obs, AutoResetState(state, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))


def auto_reset_step(reset: Callable, step: Callable, key, state: AutoResetState, action, params):
    """One step of ``step`` (no auto-reset of its own, the 6-tuple of ``Env.step``) that
    starts a new episode with ``reset(key, params)`` where the current one ended; adds
    ``final_observation``, ``episode_return`` and ``episode_length`` to ``info``."""
    step_key, reset_key = jax.random.split(key)
    obs, env_state, reward, terminated, truncated, info = step(step_key, state.env, action, params)
    done = terminated | truncated
    ep_return = state.episode_return + reward
    ep_length = state.episode_length + 1
    reset_obs, reset_state = reset(reset_key, params)
    info = dict(info, final_observation=obs, episode_return=ep_return, episode_length=ep_length)
    new = AutoResetState(
        env=jax.tree.map(lambda r, s: jnp.where(done, r, s), reset_state, env_state),
        episode_return=jnp.where(done, 0.0, ep_return),
        episode_length=jnp.where(done, 0, ep_length),
    )
    return jnp.where(done, reset_obs, obs), new, reward, terminated, truncated, info
