"""SAC (SB3 defaults): tanh-Gaussian policy, twin critics, automatic entropy tuning."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax
import jax.numpy as jnp

from jaxogn.agents import losses
from jaxogn.agents.networks import GaussianActor, TwinCritic, tanh_gaussian_sample
from jaxogn.agents.optim import adam
from jaxogn.config import AgentConfig


@dataclass(frozen=True)
class SAC:
    """Soft actor-critic over features z with ``action_dim`` continuous actions."""

    config: AgentConfig
    action_dim: int
    discrete: ClassVar[bool] = False
    has_actor: ClassVar[bool] = True
    soft_targets: ClassVar[tuple[str, ...]] = ("critic",)
    eval_groups: ClassVar[tuple[str, ...]] = ("actor", "critic")

    @classmethod
    def make(cls, config: AgentConfig, action_dim: int, num_envs: int) -> SAC:
        """From a config (``num_envs`` does not matter to SAC)."""
        return cls(config, action_dim)

    def export_head(self, graph, params: dict) -> None:
        """tanh(mean): the actor's MLP with the mean's columns only, then tanh."""
        graph.mlp("actor/MLP_0", params["actor"]["params"]["MLP_0"], "relu", self.action_dim)
        graph.add("tanh")

    @property
    def actor(self) -> GaussianActor:
        cfg = self.config
        return GaussianActor(cfg.hidden, self.action_dim, cfg.log_std_min, cfg.log_std_max)

    @property
    def critic(self) -> TwinCritic:
        return TwinCritic(self.config.hidden)

    @property
    def target_entropy(self) -> float:
        te = self.config.target_entropy
        return -float(self.action_dim) if te is None else te

    def init(self, key, z_dim: int):
        k_actor, k_critic = jax.random.split(key)
        z, a = jnp.zeros((1, z_dim)), jnp.zeros((1, self.action_dim))
        critic = self.critic.init(k_critic, z, a)
        params = {
            "actor": self.actor.init(k_actor, z),
            "critic": critic,
            "log_alpha": jnp.log(jnp.asarray(self.config.init_alpha, jnp.float32)),
        }
        return params, {"critic": critic}

    def optimisers(self, hparams):
        lr = hparams["lr"]
        return {"critic": adam(lr), "actor": adam(lr), "log_alpha": adam(lr)}

    def _sample(self, actor, z, key):
        mean, log_std = self.actor.apply(actor, z)
        return tanh_gaussian_sample(mean, log_std, key)

    def act(self, params, z, key, progress, explore: bool):
        if explore:
            return self._sample(params["actor"], z, key)[0]
        return jnp.tanh(self.actor.apply(params["actor"], z)[0])

    def td_target(self, params, target, z_next, batch, key, gamma):
        a_next, logp_next = self._sample(params["actor"], z_next, key)
        q_next = self.critic.apply(target["critic"], z_next, a_next)
        alpha = jnp.exp(params["log_alpha"])
        return losses.sac_target(
            q_next, logp_next, alpha, batch["reward"], batch["terminated"], gamma
        )

    def critic_loss(self, critic, z, action, target):
        q = self.critic.apply(critic, z, action)
        return losses.twin_mse(q, target, 0.5), {"q": jnp.mean(q[0])}

    @property
    def actor_period(self) -> int:
        """Updates per actor step."""
        return 1

    def actor_due(self, update_index):
        return jnp.ones((), bool)

    def actor_loss(self, actor, params, z, key, metrics=None):
        """The actor step's loss (``metrics``: the earlier steps', none)."""
        action, logp = self._sample(actor, z, key)
        q = self.critic.apply(params["critic"], z, action)
        alpha = jnp.exp(jax.lax.stop_gradient(params["log_alpha"]))
        loss = losses.sac_actor_loss(q, logp, alpha)
        return loss, {"actor_loss": loss, "logp": jnp.mean(logp), "alpha": alpha}

    def alpha_loss(self, log_alpha, params, z, key, metrics):
        """The temperature step's loss, on the actor step's log-probabilities."""
        return losses.alpha_loss(log_alpha, metrics["logp"], self.target_entropy), {}

    def actor_steps(self):
        """The actor's loss, then the temperature's on the actor's log-probabilities."""
        return (("actor", self.actor_loss), ("log_alpha", self.alpha_loss))

    def hard_target_due(self, iteration):
        return None
