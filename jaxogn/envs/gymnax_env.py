"""A gymnax environment (``pip install 'jaxogn[gymnax]'``, gymnax >= 1.1) as a protocol
``Env`` (``jaxogn.envs.protocol``).

    env, params = make_gymnax("Pendulum-v1")
    obs, state = env.reset(key, params)

The adapter steps gymnax's ``step_env`` (no auto-reset) with its ``is_truncated``
time limit, as gymnax's own ``step`` does, and resets with ``auto_reset_step`` (which
also keeps the episode return). Observations are flattened to float32; continuous
actions are scaled from the agent's [-1, 1] to the ``Box`` bounds of the default
params; discrete ``Discrete(n)`` actions pass through.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxogn.envs.protocol import ActionSpec, MissingPackage, auto_reset_init, auto_reset_step


def import_gymnax():
    """The ``gymnax`` module, or ``MissingPackage`` naming the extra to install."""
    try:
        import gymnax
    except ImportError:
        raise MissingPackage(
            "gymnax environments need the gymnax package: pip install 'jaxogn[gymnax]'"
        ) from None
    return gymnax


def action_spec(space) -> ActionSpec:
    """``ActionSpec`` of a gymnax ``Discrete`` or ``Box`` action space."""
    if hasattr(space, "n"):
        return ActionSpec("discrete", int(space.n))
    dim = int(np.prod(space.shape))
    low = np.broadcast_to(np.asarray(space.low, np.float64), space.shape).reshape(dim)
    high = np.broadcast_to(np.asarray(space.high, np.float64), space.shape).reshape(dim)
    return ActionSpec("continuous", dim, tuple(low.tolist()), tuple(high.tolist()))


@dataclass(frozen=True, eq=False)
class GymnaxEnv:
    """A gymnax ``Environment`` behind the protocol.

    Attributes:
        env: the gymnax environment.  name: 'gymnax:<id>'.  obs_dim, action: its specs.
        max_episode_steps: the default params' ``max_steps_in_episode`` (the
            evaluation horizon).
    """

    env: Any
    name: str
    obs_dim: int
    action: ActionSpec
    max_episode_steps: int
    episode_metrics: tuple[str, ...] = ("episode_return",)

    def _reset(self, key, params):
        obs, state = self.env.reset_env(key, params)
        return jnp.reshape(obs, -1).astype(jnp.float32), state

    def _step(self, key, state, action, params):
        obs, state, reward, terminated, info = self.env.step_env(
            key, state, self.action.scale(action), params
        )
        truncated = self.env.is_truncated(state, params)
        obs = jnp.reshape(obs, -1).astype(jnp.float32)
        reward = jnp.asarray(reward, jnp.float32).reshape(())
        return obs, state, reward, jnp.asarray(terminated, bool), jnp.asarray(truncated, bool), info

    def reset(self, key, params):
        return auto_reset_init(*self._reset(key, params))

    def step(self, key, state, action, params):
        return auto_reset_step(self._reset, self._step, key, state, action, params)


def make_gymnax(env_id: str) -> tuple[GymnaxEnv, Any]:
    """(``GymnaxEnv``, default params) of a registered gymnax id; ``ValueError`` naming
    the registered ids for an unknown one, ``MissingPackage`` without gymnax."""
    gymnax = import_gymnax()
    if env_id not in gymnax.registered_envs:
        known = ", ".join(gymnax.registered_envs)
        raise ValueError(f"unknown gymnax environment {env_id!r}; registered: {known}")
    env, params = gymnax.make(env_id)
    obs_shape = env.observation_space(params).shape
    adapter = GymnaxEnv(
        env=env,
        name=f"gymnax:{env_id}",
        obs_dim=int(np.prod(obs_shape)),
        action=action_spec(env.action_space(params)),
        max_episode_steps=int(params.max_steps_in_episode),
    )
    return adapter, params
