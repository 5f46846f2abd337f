"""The OGN env in gymnax's interface, for JAX trainers written against gymnax
(PureJaxRL, rejax, Stoix, ...)::

    env, params = jaxogn.make("OGN-v0", episode_time=20.0)   # TaskParams overrides
    obs, state = env.reset(key, params)
    obs, state, reward, done, info = env.step(key, state, action, params)
    env.observation_space(params).shape, env.action_space(params).sample(key)

``step`` auto-resets as gymnax does: where the episode ended (``done``, terminated
or truncated), ``obs`` and ``state`` already belong to a new episode; ``info`` holds
``terminated``, ``truncated``, ``discount`` (0 where terminated),
``final_observation`` (the finished episode's last observation, to bootstrap a
truncated one) and every field of ``jaxogn.env.step``'s info. This is gymnax's
classic 5-tuple, the one PureJaxRL's loops unpack; ``jaxogn.env.step`` keeps the
6-tuple (separate terminated and truncated) that the trainer uses.

Ids: 'OGN-v0' (target sensors, O_TS) and 'OGN-TC-v0' (target coordinates, O_TC). The
keyword arguments of ``make`` are ``TaskParams`` fields (targets, episode_time, a
variant such as ``wind={}``) or ``EnvParams`` fields (``action_type='discrete'``,
``backend='mjx'``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxogn import env as ogn
from jaxogn.env import EnvParams, EnvState
from jaxogn.task.params import TaskParams, make_task

#: id -> the observation kind of its ``EnvParams``.
IDS = {"OGN-v0": "ts", "OGN-TC-v0": "tc"}


@dataclass(frozen=True)
class Box:
    """gymnax's ``spaces.Box``: arrays of ``shape`` within [low, high]."""

    low: float
    high: float
    shape: tuple[int, ...]
    dtype: jnp.dtype = jnp.float32

    def sample(self, key) -> jnp.ndarray:
        return jax.random.uniform(key, self.shape, self.dtype, self.low, self.high)

    def contains(self, x) -> jnp.ndarray:
        x = jnp.asarray(x)
        return (x.shape == self.shape) & jnp.all((x >= self.low) & (x <= self.high))


@dataclass(frozen=True)
class Discrete:
    """gymnax's ``spaces.Discrete``: the integers 0 .. n - 1."""

    n: int
    shape: tuple[int, ...] = ()
    dtype: jnp.dtype = jnp.int32

    def sample(self, key) -> jnp.ndarray:
        return jax.random.randint(key, self.shape, 0, self.n, self.dtype)

    def contains(self, x) -> jnp.ndarray:
        x = jnp.asarray(x)
        return (x >= 0) & (x < self.n)


@dataclass(frozen=True, eq=False)
class OGNGymnaxEnv:
    """Object-goal navigation with gymnax's methods (see the module docstring).

    Attributes:
        name: the id it was made with.  params: its default ``EnvParams``.

    Compared and hashed by identity, so it can be a static argument of ``jax.jit``.
    """

    name: str
    params: EnvParams

    @property
    def default_params(self) -> EnvParams:
        return self.params

    @property
    def num_actions(self) -> int:
        """Number of discrete actions, or the continuous action size (4)."""
        return self.params.action_dim

    def reset(self, key, params: EnvParams | None = None) -> tuple[jnp.ndarray, EnvState]:
        """A new episode: (obs (obs_dim,), state)."""
        return self.reset_env(key, self.params if params is None else params)

    def step(self, key, state: EnvState, action, params: EnvParams | None = None):
        """One agent step with gymnax's auto-reset: (obs, state, reward, done, info)."""
        params = self.params if params is None else params
        key_step, key_reset = jax.random.split(key)
        obs, state, reward, done, info = self.step_env(key_step, state, action, params)
        obs_reset, state_reset = self.reset_env(key_reset, params)
        state = jax.tree.map(lambda r, s: jnp.where(done, r, s), state_reset, state)
        return jnp.where(done, obs_reset, obs), state, reward, done, info

    def reset_env(self, key, params: EnvParams) -> tuple[jnp.ndarray, EnvState]:
        """gymnax's reset hook: ``jaxogn.env.reset``."""
        return ogn.reset(key, params)

    def step_env(self, key, state: EnvState, action, params: EnvParams):
        """gymnax's step hook, without the reset: (obs, state, reward, done, info)."""
        obs, state, reward, terminated, truncated, info = ogn.step(key, state, action, params)
        info = dict(
            info,
            terminated=terminated,
            truncated=truncated,
            discount=1.0 - terminated.astype(jnp.float32),
            final_observation=obs,
        )
        return obs, state, reward, terminated | truncated, info

    def observation_space(self, params: EnvParams | None = None) -> Box:
        """Observations: (obs_dim,) floats in [-1, 1]."""
        return Box(-1.0, 1.0, (self.params.obs_dim if params is None else params.obs_dim,))

    def action_space(self, params: EnvParams | None = None) -> Box | Discrete:
        """Actions: (4,) floats in [-1, 1] (body velocity and yaw-rate commands, scaled
        by ``TaskParams.action_scale``), or one of 9 discrete actions."""
        params = self.params if params is None else params
        if params.discrete:
            return Discrete(params.action_dim)
        return Box(-1.0, 1.0, (params.action_dim,))


def make(env_id: str = "OGN-v0", **overrides) -> tuple[OGNGymnaxEnv, EnvParams]:
    """(env, default params) of ``env_id`` with ``TaskParams`` / ``EnvParams`` field
    overrides (``ValueError`` for an unknown id or field)."""
    if env_id not in IDS:
        raise ValueError(f"unknown env id {env_id!r}; choose one of {', '.join(IDS)}")
    task_fields = set(TaskParams.__dataclass_fields__)
    env_fields = set(EnvParams.__dataclass_fields__) - {"task"}
    unknown = sorted(set(overrides) - task_fields - env_fields)
    if unknown:
        raise ValueError(f"unknown OGN field(s) {', '.join(unknown)}: not TaskParams or EnvParams")
    task = make_task({k: v for k, v in overrides.items() if k in task_fields})
    env_overrides = {k: v for k, v in overrides.items() if k in env_fields}
    params = EnvParams(**{"observation": IDS[env_id], **env_overrides, "task": task})
    return OGNGymnaxEnv(env_id, params), params
