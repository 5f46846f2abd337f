"""``jaxogn.Policy``: one seed of a trained run as a callable policy::

    policy = jaxogn.Policy.load("runs/td3-smoke", seed=0)
    action = policy.act(obs)   # obs (obs_dim,) or (N, obs_dim)

``act`` is the deterministic evaluation policy (``Agent.act(..., explore=False)``),
what ``jaxogn eval`` scores and ``jaxogn export`` writes. A NumPy observation runs
the exported layer list with NumPy (``jaxogn.export.numpy_policy``) and returns NumPy;
a JAX array (or a tracer, inside ``jit``/``vmap``) runs the agent in JAX and returns
JAX. Continuous actions are (..., 4) in [-1, 1], DQN's (...,) indices into
``jaxogn.task.params.DISCRETE_ACTIONS``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxogn.agents import Agent, AgentState
from jaxogn.env import EnvParams


@dataclass(frozen=True, eq=False)
class Policy:
    """One seed's evaluation policy.

    Attributes:
        agent: the run's agent.  state: its ``AgentState`` for this seed (no seed axis).
        env: the run's ``EnvParams`` (observation kind and size, action type).
        method: display name.  seed: seed index.  chunk: the checkpoint's chunk.
    """

    agent: Agent
    state: AgentState
    env: EnvParams
    method: str
    seed: int
    chunk: int

    @staticmethod
    def load(run, seed: int = 0, chunk: int | None = None) -> Policy:
        """Seed ``seed`` of the run directory ``run`` at checkpoint ``chunk`` (default:
        the latest); ``ValueError`` for a seed the run lacks."""
        from jaxogn.experiment import runner
        from jaxogn.experiment.rundir import read_config

        config = read_config(Path(run) / "config.json")
        if not 0 <= seed < config.num_seeds:
            last = config.num_seeds - 1
            raise ValueError(f"seed {seed} is out of range: {run} has seeds 0..{last}")
        trainer, state, chunk = runner.restore(run, chunk, devices=1)
        seed_state = jax.tree.map(lambda x: jnp.asarray(x[seed]), state.seeds.agent)
        return Policy(trainer.agent, seed_state, trainer.env, config.method, seed, chunk)

    def act(self, obs):
        """The action for ``obs`` (obs_dim,) or (N, obs_dim): NumPy in, NumPy out;
        JAX in, JAX out."""
        if isinstance(obs, np.ndarray):
            return self.numpy(obs)
        return self._jax_act(jnp.asarray(obs, jnp.float32))

    def _jax_act(self, obs: jnp.ndarray) -> jnp.ndarray:
        batch = obs[None] if obs.ndim == 1 else obs
        key = jax.random.PRNGKey(0)  # unused: the evaluation policy draws nothing
        action = self.agent.act(self.state, batch, key, 1.0, explore=False)
        return action[0] if obs.ndim == 1 else action

    @functools.cached_property
    def numpy(self) -> Callable[[np.ndarray], np.ndarray]:
        """The NumPy forward pass of this policy (the layers ``jaxogn export`` writes):
        obs (..., obs_dim) -> actions, NumPy alone."""
        from jaxogn.export import numpy_policy

        return numpy_policy(self.agent, jax.tree.map(np.asarray, self.state))
