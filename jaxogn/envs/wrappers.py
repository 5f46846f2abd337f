"""Auto-reset with episode statistics, over the pure env functions.

``step`` resets an episode that ended (terminated or truncated) in the same call and
returns the new episode's first observation; the pre-reset observation is in
``info["final_observation"]``, and the finished episode's return, length and success
in ``info["episode_return"]``, ``["episode_length"]``, ``["episode_success"]``
(meaningful where ``terminated | truncated``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxogn import env
from jaxogn.env import EnvParams, EnvState


@struct.dataclass
class AutoResetState:
    """Env state plus the running return and length of the current episode."""

    env: EnvState
    episode_return: jnp.ndarray
    episode_length: jnp.ndarray


def reset(key, params: EnvParams) -> tuple[jnp.ndarray, AutoResetState]:
    """``env.reset`` with zeroed episode statistics."""
    obs, state = env.reset(key, params)
    return obs, AutoResetState(state, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))


def step(key, state: AutoResetState, action, params: EnvParams):
    """``env.step`` that starts a new episode where the current one ended."""
    step_key, reset_key = jax.random.split(key)
    obs, env_state, reward, terminated, truncated, info = env.step(
        step_key, state.env, action, params
    )
    done = terminated | truncated
    ep_return = state.episode_return + reward
    ep_length = state.episode_length + 1
    reset_obs, reset_state = env.reset(reset_key, params)
    info = dict(
        info,
        final_observation=obs,
        episode_return=ep_return,
        episode_length=ep_length,
        episode_success=info["success"],
    )
    new = AutoResetState(
        env=jax.tree.map(lambda r, s: jnp.where(done, r, s), reset_state, env_state),
        episode_return=jnp.where(done, 0.0, ep_return),
        episode_length=jnp.where(done, 0, ep_length),
    )
    return jnp.where(done, reset_obs, obs), new, reward, terminated, truncated, info
