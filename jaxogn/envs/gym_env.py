"""Gymnasium front ends over the pure env functions, for SB3 and other ecosystem tools.

- ``OGNGymEnv``: one ``gymnasium.Env``. Each ``step`` is one jitted call of
  ``jaxogn.env.step`` (the PRNG key split inside it) and one device-to-host transfer.
- ``OGNVectorEnv``: a ``gymnasium.vector.VectorEnv`` of ``num_envs`` envs stepped by one
  jitted ``vmap`` of ``jaxogn.envs.wrappers.step`` (auto-reset in the same step,
  ``AutoresetMode.SAME_STEP``: ``info["final_obs"]`` / ``info["final_info"]`` hold the
  ended episodes' last observation and step info, masked by ``info["_final_obs"]`` /
  ``info["final_info"]["_<key>"]``).

Both run the very same dynamics as the JAX training code. The jitted functions are
module-level and take the params as an argument, so every instance with the same static
configuration shares one compilation. Actions are validated on the host: a wrong shape,
dtype, a non-finite value or a value outside the action space raises ``ValueError``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from jaxogn import env
from jaxogn.env import EnvParams
from jaxogn.envs import wrappers
from jaxogn.task.params import NUM_DISCRETE_ACTIONS


def _params(params: EnvParams | None, overrides: dict) -> EnvParams:
    if params is not None and overrides:
        raise ValueError("pass either params or keyword overrides, not both")
    return env.make(**overrides) if params is None else params


def _spaces(params: EnvParams) -> tuple[spaces.Space, spaces.Box]:
    """Single-env (action space, observation space)."""
    if params.discrete:
        action = spaces.Discrete(NUM_DISCRETE_ACTIONS)
    else:
        action = spaces.Box(-1.0, 1.0, (4,), np.float32)
    return action, spaces.Box(-1.0, 1.0, (params.obs_dim,), np.float32)


def _check_actions(params: EnvParams, actions, batch_shape: tuple[int, ...]) -> np.ndarray:
    """Host-side validation: float32 (*batch, 4) in [-1, 1] or int32 (*batch,) in [0, 9)."""
    arr = np.asarray(actions)
    if params.discrete:
        if arr.shape == (*batch_shape, 1):
            arr = arr[..., 0]
        if arr.shape != batch_shape or not np.issubdtype(arr.dtype, np.integer):
            raise ValueError(
                f"discrete actions must be integers of shape {batch_shape}, got "
                f"{arr.dtype} of shape {arr.shape}"
            )
        bad = (arr < 0) | (arr >= NUM_DISCRETE_ACTIONS)
        if np.any(bad):
            raise ValueError(
                f"discrete actions must be in [0, {NUM_DISCRETE_ACTIONS}), got {_first(arr, bad)}"
            )
        return arr.astype(np.int32)
    if arr.shape != (*batch_shape, 4) or not np.issubdtype(arr.dtype, np.number):
        raise ValueError(
            f"continuous actions must be numbers of shape {(*batch_shape, 4)}, got "
            f"{arr.dtype} of shape {arr.shape}"
        )
    arr = arr.astype(np.float32)
    bad = ~(np.abs(arr) <= 1.0)  # also catches NaN
    if np.any(bad):
        raise ValueError(
            f"continuous actions must be finite and in [-1, 1], got {_first(arr, bad)}"
        )
    return arr


def _first(arr: np.ndarray, bad: np.ndarray) -> str:
    """The first offending entry of ``arr`` as "value at index (i, ...)"."""
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{arr[index]} at index {index}"


def _step_outputs(params: EnvParams, key, state, action):
    """``(key, state, (obs, reward, terminated, truncated, info))`` of one env step."""
    key, step_key = jax.random.split(key)
    obs, state, reward, terminated, truncated, info = env.step(step_key, state, action, params)
    return key, state, (obs, reward, terminated, truncated, info)


def _packed_step(params: EnvParams, key, state, action):
    """``_step_outputs`` with the host-bound outputs packed into one float32 vector, so
    that a step costs a single device-to-host transfer (ints and flags are exact)."""
    key, state, out = _step_outputs(params, key, state, action)
    flat = [jnp.ravel(leaf).astype(jnp.float32) for leaf in jax.tree.leaves(out)]
    return key, state, jnp.concatenate(flat)


class _Unpacker:
    """Host-side inverse of the packing in ``_packed_step`` for outputs shaped like
    ``example`` (a pytree of ``jax.ShapeDtypeStruct``): NumPy arrays, 0-d ones as NumPy
    scalars."""

    def __init__(self, example):
        leaves, self.treedef = jax.tree.flatten(example)
        self.shapes = [leaf.shape for leaf in leaves]
        self.dtypes = [np.dtype(leaf.dtype) for leaf in leaves]
        self.splits = np.cumsum([int(np.prod(shape)) for shape in self.shapes])[:-1]

    def __call__(self, flat: np.ndarray):
        parts = np.split(flat, self.splits)
        leaves = [
            p.reshape(shape).astype(dtype)[()]
            for p, shape, dtype in zip(parts, self.shapes, self.dtypes, strict=True)
        ]
        return jax.tree.unflatten(self.treedef, leaves)


_single_step = jax.jit(_packed_step)
_single_reset = jax.jit(env.reset)
_single_reset_to_target = jax.jit(env.reset_to_target)


class OGNGymEnv(gym.Env):
    """The OGN task as one gymnasium env.

    Args:
        params: env params (default ``EnvParams()``), or keyword overrides for
            ``jaxogn.env.make`` (e.g. ``action_type="discrete"``).

    ``reset(seed=..., options={"target_index": i})`` starts at target ``i`` of
    ``params.task.targets`` (drawn uniformly without it). ``info`` of ``step`` holds
    every reward term, the zone flags and ``cause`` (an index into
    ``jaxogn.env.CAUSES``) as NumPy scalars, and ``position`` (3,).
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, params: EnvParams | None = None, **overrides):
        self.params = _params(params, overrides)
        self._device_params = jax.device_put(self.params)  # no host conversion per call
        self.action_space, self.observation_space = _spaces(self.params)
        self._num_targets = int(np.asarray(self.params.task.targets).shape[0])
        self._key = None
        self._state = None
        key = jax.random.key(0)
        _, state = jax.eval_shape(env.reset, key, self._device_params)
        shape, dtype = ((), np.int32) if self.params.discrete else ((4,), np.float32)
        action = jax.ShapeDtypeStruct(shape, dtype)
        outputs = jax.eval_shape(_step_outputs, self._device_params, key, state, action)
        self._unpack = _Unpacker(outputs[2])

    @property
    def state(self):
        """The current ``jaxogn.env.EnvState`` (None before the first reset)."""
        return self._state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._key is None:
            self._key = jax.random.key(int(self.np_random.integers(2**31)))
        target_index = (options or {}).get("target_index")
        if target_index is None:
            self._key, reset_key = jax.random.split(self._key)
            obs, self._state = _single_reset(reset_key, self._device_params)
        else:
            if not (
                isinstance(target_index, int | np.integer) and 0 <= target_index < self._num_targets
            ):
                raise ValueError(
                    f"options['target_index'] must be an int in [0, {self._num_targets}), "
                    f"got {target_index!r}"
                )
            self._key, reset_key = jax.random.split(self._key)
            obs, self._state = _single_reset_to_target(
                self._device_params, np.int32(target_index), reset_key
            )
        return np.asarray(obs), {"target_index": np.asarray(self._state.target_index)[()]}

    def step(self, action):
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = _check_actions(self.params, action, ())
        self._key, self._state, out = _single_step(
            self._device_params, self._key, self._state, action
        )
        obs, reward, terminated, truncated, info = self._unpack(np.asarray(out))
        return obs, float(reward), bool(terminated), bool(truncated), info


def _vector_reset(params: EnvParams, key, num_envs: int):
    key, reset_key = jax.random.split(key)
    keys = jax.random.split(reset_key, num_envs)
    obs, state = jax.vmap(wrappers.reset, in_axes=(0, None))(keys, params)
    return key, state, obs


def _vector_step(params: EnvParams, key, state, actions):
    key, step_key = jax.random.split(key)
    keys = jax.random.split(step_key, actions.shape[0])
    out = jax.vmap(wrappers.step, in_axes=(0, 0, 0, None))(keys, state, actions, params)
    obs, state, reward, terminated, truncated, info = out
    return key, state, (obs, reward, terminated, truncated, info)


_vector_reset_jit = jax.jit(_vector_reset, static_argnums=2)
_vector_step_jit = jax.jit(_vector_step)
_EPISODE_KEYS = {"episode_return": "r", "episode_length": "l", "episode_success": "success"}


class OGNVectorEnv(VectorEnv):
    """``num_envs`` OGN envs with same-step auto-reset, stepped in one jitted call.

    ``step`` returns the new episode's first observation where an episode ended; the
    ended episode's last observation is in ``info["final_obs"]`` (an object array, None
    elsewhere) and its step info in ``info["final_info"]``. Top-level info keys hold the
    step terms of the envs that did not reset (mask ``info["_<key>"]``) and, where an
    episode ended, ``info["episode"] = {"r", "l", "success"}`` (mask ``info["_episode"]``).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, params: EnvParams | None = None, **overrides):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.params = _params(params, overrides)
        self._device_params = jax.device_put(self.params)
        self.num_envs = num_envs
        self.single_action_space, self.single_observation_space = _spaces(self.params)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._key = None
        self.state = None  #: the batched ``jaxogn.envs.wrappers.AutoResetState``

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"OGNVectorEnv.reset takes no options, got {sorted(options)}")
        if seed is not None or self._key is None:
            self._key = jax.random.key(int(self.np_random.integers(2**31)))
        self._key, self.state, obs = _vector_reset_jit(
            self._device_params, self._key, self.num_envs
        )
        return np.asarray(obs), {}

    def step(self, actions):
        if self.state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = _check_actions(self.params, actions, (self.num_envs,))
        self._key, self.state, out = _vector_step_jit(
            self._device_params, self._key, self.state, jnp.asarray(actions)
        )
        obs, reward, terminated, truncated, info = jax.device_get(out)
        done = terminated | truncated
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = info["final_observation"][i]
        episode = {short: info.pop(key) for key, short in _EPISODE_KEYS.items()}
        info.pop("final_observation")
        final_info = dict(info)
        final_info.update({f"_{k}": done for k in info})
        infos = dict(info)
        infos.update({f"_{k}": ~done for k in info})
        infos.update(
            episode=episode,
            _episode=done,
            final_obs=final_obs,
            _final_obs=done,
            final_info=final_info,
            _final_info=done,
        )
        return obs, reward, terminated, truncated, infos
