"""DQN (SB3 defaults): Huber loss, epsilon-greedy, hard target copy every N env steps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp

from jaxogn.agents import losses
from jaxogn.agents.networks import QNetwork
from jaxogn.agents.optim import adam
from jaxogn.config import AgentConfig


def linear_epsilon(cfg: AgentConfig, progress):
    """SB3's linear schedule: ``eps_start -> eps_end`` over the first ``eps_fraction``."""
    frac = jnp.clip(progress / cfg.eps_fraction, 0.0, 1.0)
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


@dataclass(frozen=True)
class DQN:
    """Q-learning over features z with ``num_actions`` discrete actions.

    ``target_every`` is the hard-update period in env iterations (SB3 counts env
    steps: ``target_update_interval // num_envs``).
    """

    config: AgentConfig
    num_actions: int
    target_every: int
    discrete: ClassVar[bool] = True
    has_actor: ClassVar[bool] = False
    soft_targets: ClassVar[tuple[str, ...]] = ()
    eval_groups: ClassVar[tuple[str, ...]] = ("critic",)

    @classmethod
    def make(cls, config: AgentConfig, action_dim: int, num_envs: int) -> DQN:
        """From a config: SB3's target period in env steps, counted in iterations."""
        return cls(config, action_dim, max(config.target_update_interval // num_envs, 1))

    def export_head(self, graph, params: dict) -> None:
        """The greedy policy's layers: the Q-network's MLP, then argmax."""
        graph.mlp("critic/MLP_0", params["critic"]["params"]["MLP_0"], "relu")
        graph.add("argmax")

    @property
    def net(self) -> QNetwork:
        return QNetwork(self.config.hidden, self.num_actions)

    def init(self, key, z_dim: int):
        q = self.net.init(key, jnp.zeros((1, z_dim)))
        return {"critic": q}, {"critic": q}

    def optimisers(self, hparams):
        return {"critic": adam(hparams["lr"], self.config.max_grad_norm)}

    def act(self, params, z, key, progress, explore: bool):
        greedy = jnp.argmax(self.net.apply(params["critic"], z), axis=-1).astype(jnp.int32)
        if not explore:
            return greedy
        k_rand, k_coin = jax.random.split(key)
        random = jax.random.randint(k_rand, greedy.shape, 0, self.num_actions)
        coin = jax.random.uniform(k_coin, greedy.shape) < linear_epsilon(self.config, progress)
        return jnp.where(coin, random, greedy)

    def td_target(self, params, target, z_next, batch, key, gamma):
        q_next = self.net.apply(target["critic"], z_next)
        return losses.dqn_target(q_next, batch["reward"], batch["terminated"], gamma)

    def critic_loss(self, critic, z, action, target):
        q = self.net.apply(critic, z)
        return losses.dqn_loss(q, action, target), {"q": jnp.mean(jnp.max(q, axis=-1))}

    actor_period: ClassVar[None] = None

    def hard_target_due(self, iteration):
        """The hard target copy (Q-network and target encoder) every ``target_every``
        env iterations."""
        return iteration % self.target_every == 0
