"""A Brax environment (``pip install 'jaxogn[brax]'``) as a protocol ``Env``
(``jaxogn.envs.protocol``).

    env, params = make_brax("inverted_pendulum")   # params: None
    obs, state = env.reset(key, params)

Written against Brax's documented ``Env`` API only: ``reset(rng) -> State``,
``step(State, action) -> State`` with ``obs``, ``reward`` and ``done`` fields,
``observation_size`` and ``action_size``; any object with those works (the tests use a
hand-written one). Brax's raw envs have no time limit: the adapter counts steps and
truncates at ``episode_length`` (Brax's training default, 1000), where Brax's own
``EpisodeWrapper`` marks the step done, and resets with ``auto_reset_step`` (a fresh
``reset`` per ended episode). ``done`` is termination (no bootstrap). Brax envs take
actions in [-1, 1] (Brax's own trainers squash to it), so the agent's actions pass
through unscaled.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
from flax import struct

from jaxogn.envs.protocol import ActionSpec, MissingPackage, auto_reset_init, auto_reset_step

#: Brax's ``envs.get_environment`` backend used by default: MuJoCo XLA, the one of
#: Brax 0.14's pipelines that runs with MuJoCo >= 4 ('generalized', 'positional' and
#: 'spring' read a model field MuJoCo 4 removed).
DEFAULT_BACKEND = "mjx"
EPISODE_LENGTH = 1000


@struct.dataclass
class BraxState:
    """Brax's ``State`` and the agent steps taken in the episode."""

    env: Any
    time: jnp.ndarray


@dataclass(frozen=True, eq=False)
class BraxEnv:
    """A Brax ``Env`` behind the protocol (see the module docstring).

    Attributes:
        env: the Brax environment.  name: 'brax:<name>'.
        episode_length: agent steps after which an episode is truncated (also the
            evaluation horizon, ``max_episode_steps``).
    """

    env: Any
    name: str
    episode_length: int = EPISODE_LENGTH
    episode_metrics: tuple[str, ...] = ("episode_return",)

    def __post_init__(self):
        if not isinstance(self.env.observation_size, int):
            raise ValueError(f"{self.name}: only flat observations are supported")
        if not (isinstance(self.episode_length, int) and self.episode_length >= 1):
            raise ValueError(f"episode_length must be an int >= 1, got {self.episode_length!r}")

    @property
    def obs_dim(self) -> int:
        return int(self.env.observation_size)

    @property
    def action(self) -> ActionSpec:
        n = int(self.env.action_size)
        return ActionSpec("continuous", n, (-1.0,) * n, (1.0,) * n)

    @property
    def max_episode_steps(self) -> int:
        return self.episode_length

    def _reset(self, key, params):
        state = self.env.reset(key)
        return state.obs.astype(jnp.float32), BraxState(state, jnp.zeros((), jnp.int32))

    def _step(self, key, state: BraxState, action, params):
        new = self.env.step(state.env, self.action.scale(action))
        time = state.time + 1
        terminated = new.done > 0.5
        truncated = ~terminated & (time >= self.episode_length)
        reward = jnp.asarray(new.reward, jnp.float32)
        return new.obs.astype(jnp.float32), BraxState(new, time), reward, terminated, truncated, {}

    def reset(self, key, params):
        return auto_reset_init(*self._reset(key, params))

    def step(self, key, state, action, params):
        return auto_reset_step(self._reset, self._step, key, state, action, params)


def make_brax(
    name: str, backend: str = DEFAULT_BACKEND, episode_length: int = EPISODE_LENGTH
) -> tuple[BraxEnv, None]:
    """(``BraxEnv``, None) of a registered Brax env (``brax.envs.get_environment``);
    ``ValueError`` naming the registered envs for an unknown one, ``MissingPackage``
    without Brax."""
    try:
        from brax import envs
    except ImportError:
        raise MissingPackage(
            "Brax environments need the brax package: pip install 'jaxogn[brax]'"
        ) from None
    try:
        env = envs.get_environment(name, backend=backend)
    except KeyError:
        known = ", ".join(getattr(envs, "_envs", ()))
        raise ValueError(f"unknown Brax environment {name!r}; registered: {known}") from None
    return BraxEnv(env=env, name=f"brax:{name}", episode_length=episode_length), None
