"""Gymnasium ids of the task, registered on ``import jaxogn``::

    import gymnasium as gym
    import jaxogn  # noqa: F401

    env = gym.make("jaxogn/OGN-v0")        # target sensors (O_TS), continuous actions
    env = gym.make("jaxogn/OGN-TC-v0")     # target coordinates (O_TC)
    env = gym.make("jaxogn/OGN-v0", action_type="discrete")  # any jaxogn.env.make override
    envs = gym.make_vec("jaxogn/OGN-v0", num_envs=64, vectorization_mode="vector_entry_point")

Registering imports gymnasium only; the env (and JAX) load on ``gym.make``.
"""

from __future__ import annotations

import gymnasium as gym

#: The most agent steps of an episode: the 60 s episode at the shortest reaction time
#: (5 control periods of 32 ms). The env truncates on its own clock first; gymnasium's
#: TimeLimit at this bound never cuts an episode short.
MAX_EPISODE_STEPS = 375
#: id -> keyword arguments of ``OGNGymEnv`` / ``OGNVectorEnv``.
IDS = {"jaxogn/OGN-v0": {"observation": "ts"}, "jaxogn/OGN-TC-v0": {"observation": "tc"}}


def register() -> None:
    """Register ``IDS`` with gymnasium (once)."""
    for env_id, kwargs in IDS.items():
        if env_id not in gym.registry:
            gym.register(
                env_id,
                entry_point="jaxogn.envs.gym_env:OGNGymEnv",
                vector_entry_point="jaxogn.envs.registration:make_vector",
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs=kwargs,
            )


def make_vector(num_envs: int, max_episode_steps: int | None = None, **kwargs):
    """``gym.make_vec``'s entry point: an ``OGNVectorEnv``. It passes the spec's
    ``max_episode_steps``, which the env's own clock enforces (other limits: set the
    task's ``episode_time``)."""
    from jaxogn.envs.gym_env import OGNVectorEnv

    if max_episode_steps not in (None, MAX_EPISODE_STEPS):
        raise ValueError(
            f"max_episode_steps {max_episode_steps}: the vector env's episodes end on the "
            "task's clock; pass task={'episode_time': seconds} instead"
        )
    return OGNVectorEnv(num_envs, **kwargs)
