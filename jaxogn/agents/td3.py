"""TD3 (SB3 defaults): twin critics, target policy smoothing, delayed actor updates."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp

from jaxogn.agents import losses
from jaxogn.agents.networks import DeterministicActor, TwinCritic
from jaxogn.agents.optim import adam
from jaxogn.config import AgentConfig


@dataclass(frozen=True)
class TD3:
    """Deterministic actor-critic over features z with ``action_dim`` continuous actions."""

    config: AgentConfig
    action_dim: int
    discrete: ClassVar[bool] = False
    has_actor: ClassVar[bool] = True
    soft_targets: ClassVar[tuple[str, ...]] = ("critic", "actor")
    eval_groups: ClassVar[tuple[str, ...]] = ("actor", "critic")

    @classmethod
    def make(cls, config: AgentConfig, action_dim: int, num_envs: int) -> TD3:
        """From a config (``num_envs`` does not matter to TD3)."""
        return cls(config, action_dim)

    def export_head(self, graph, params: dict) -> None:
        """The deterministic actor's layers: its MLP, then tanh."""
        graph.mlp("actor/MLP_0", params["actor"]["params"]["MLP_0"], "relu")
        graph.add("tanh")

    @property
    def actor(self) -> DeterministicActor:
        return DeterministicActor(self.config.hidden, self.action_dim)

    @property
    def critic(self) -> TwinCritic:
        return TwinCritic(self.config.hidden)

    def init(self, key, z_dim: int):
        k_actor, k_critic = jax.random.split(key)
        z, a = jnp.zeros((1, z_dim)), jnp.zeros((1, self.action_dim))
        params = {"actor": self.actor.init(k_actor, z), "critic": self.critic.init(k_critic, z, a)}
        return params, dict(params)

    def optimisers(self, hparams):
        return {"critic": adam(hparams["lr"]), "actor": adam(hparams["lr"])}

    def act(self, params, z, key, progress, explore: bool):
        action = self.actor.apply(params["actor"], z)
        if not explore:
            return action
        noise = self.config.exploration_noise * jax.random.normal(key, action.shape)
        return jnp.clip(action + noise, -1.0, 1.0)

    def td_target(self, params, target, z_next, batch, key, gamma):
        cfg = self.config
        a_next = losses.smoothed_target_action(
            self.actor.apply(target["actor"], z_next), key, cfg.target_noise, cfg.target_noise_clip
        )
        q_next = self.critic.apply(target["critic"], z_next, a_next)
        return losses.td3_target(q_next, batch["reward"], batch["terminated"], gamma)

    def critic_loss(self, critic, z, action, target):
        q = self.critic.apply(critic, z, action)
        return losses.twin_mse(q, target, 1.0), {"q": jnp.mean(q[0])}

    @property
    def actor_period(self) -> int:
        """Updates per actor step."""
        return self.config.policy_delay

    def actor_due(self, update_index):
        return (update_index + 1) % self.config.policy_delay == 0

    def actor_loss(self, actor, params, z, key, metrics=None):
        """The actor step's loss (``metrics``: the earlier steps', none)."""
        q1 = self.critic.apply(params["critic"], z, self.actor.apply(actor, z))[0]
        loss = losses.td3_actor_loss(q1)
        return loss, {"actor_loss": loss}

    def actor_steps(self):
        """The actor's loss, on the actor."""
        return (("actor", self.actor_loss),)

    def hard_target_due(self, iteration):
        return None
