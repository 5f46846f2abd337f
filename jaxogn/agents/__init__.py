"""DQN, TD3 and SAC behind one interface (``Agent``), composed with a representation."""

from __future__ import annotations

from jaxogn.agents.base import Agent, AgentState
from jaxogn.agents.registry import make_representation
from jaxogn.config import AgentConfig, ReprConfig
from jaxogn.kinds import ALGORITHMS

__all__ = ["Agent", "AgentState", "make_agent"]


def make_agent(
    agent: AgentConfig, representation: ReprConfig, obs_dim: int, action_dim: int, num_envs: int = 1
) -> Agent:
    """Compose the algorithm of ``agent.algo`` (its class declared in ``jaxogn.kinds``)
    with the representation.

    Args:
        agent, representation: configs.  obs_dim: observation size.
        action_dim: continuous action size (TD3/SAC) or number of actions (DQN).
        num_envs: envs per seed (DQN's target period counts env steps).
    """
    algo = ALGORITHMS[agent.algo].load().make(agent, action_dim, num_envs)
    rep = make_representation(representation, obs_dim, action_dim, algo.discrete)
    return Agent(algo=algo, repr=rep, repr_config=representation)
