"""Auto-reset with episode statistics, over the pure env functions.

``step`` resets an episode that ended (terminated or truncated) in the same call and
returns the new episode's first observation; the pre-reset observation is in
``info["final_observation"]``, and the finished episode's return, length and success
in ``info["episode_return"]``, ``["episode_length"]``, ``["episode_success"]``
(meaningful where ``terminated | truncated``). The auto-reset itself is the protocol's
(``jaxogn.envs.protocol.auto_reset_step``), shared with the other envs' adapters.
"""

from __future__ import annotations

from jaxogn import env
from jaxogn.env import EnvParams
from jaxogn.envs.protocol import AutoResetState, auto_reset_init, auto_reset_step

__all__ = ["AutoResetState", "reset", "step"]


def reset(key, params: EnvParams):
    """``env.reset`` with zeroed episode statistics: (obs, ``AutoResetState``)."""
    return auto_reset_init(*env.reset(key, params))


def step(key, state: AutoResetState, action, params: EnvParams):
    """``env.step`` that starts a new episode where the current one ended."""
    obs, new, reward, terminated, truncated, info = auto_reset_step(
        env.reset, env.step, key, state, action, params
    )
    info = dict(info, episode_success=info["success"])
    return obs, new, reward, terminated, truncated, info
