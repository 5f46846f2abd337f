"""The OGN env (``jaxogn.env`` with ``jaxogn.envs.wrappers``' auto-reset) as a protocol
``Env`` (``jaxogn.envs.protocol``). Its params are ``EnvParams``; its agent actions
are already the env's own ([-1, 1]^4 velocity and yaw-rate commands, or one of the 9
discrete actions), so ``ActionSpec`` bounds are [-1, 1] and nothing is rescaled.
"""

from __future__ import annotations

from dataclasses import dataclass

from jaxogn.env import EnvParams
from jaxogn.envs import wrappers
from jaxogn.envs.protocol import ActionSpec


@dataclass(frozen=True)
class OGNEnv:
    """The object-goal navigation task (see ``jaxogn.env``) for ``EnvParams`` of this
    observation and action type (the static fields; build with ``for_params``)."""

    obs_dim: int
    action: ActionSpec
    name: str = "ogn"
    episode_metrics: tuple[str, ...] = ("episode_return", "episode_success")

    @staticmethod
    def for_params(params: EnvParams) -> OGNEnv:
        n = params.action_dim
        low, high = ((), ()) if params.discrete else ((-1.0,) * n, (1.0,) * n)
        return OGNEnv(obs_dim=params.obs_dim, action=ActionSpec(params.action_type, n, low, high))

    def reset(self, key, params: EnvParams):
        return wrappers.reset(key, params)

    def step(self, key, state, action, params: EnvParams):
        return wrappers.step(key, state, action, params)
