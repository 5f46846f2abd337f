"""TD3-Ni: minimalist self-predictive RL (Ni et al., ICLR 2024), the ZP loss."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxogn.nn import MLP
from jaxogn.representations.base import LatentRepresentation
from jaxogn.representations.losses import squared_l2


@dataclasses.dataclass(frozen=True)
class Ni(LatentRepresentation):
    """TD3-Ni (Ni et al. 2024, ZP with the online encoder as target): ELU encoder and
    latent model (named ``transition``); loss sum_d (model(z, a) - sg(f(o')))^2, mean
    over the batch, as their code's 'l2' objective. The Polyak target encoder only
    serves TD targets; the actor sees the online z, detached."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        h, mh = c.hidden_dim, c.model_hidden_dim
        return {
            "encoder": (MLP((h, h), c.latent_dim, nn.elu), self.obs_dim),
            "transition": (MLP((mh, mh), c.latent_dim, nn.elu), c.latent_dim + self.action_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        z = self._embed(online, obs, None)
        z_next_hat = self._apply("transition", online, jnp.concatenate([z, action], -1))
        z_next = jax.lax.stop_gradient(self._embed(online, next_obs, None))
        return z, squared_l2(z_next_hat, z_next), {}

    def export_encoder(self, graph, encoder):
        """The ELU MLP."""
        graph.mlp("repr/encoder", encoder, "elu")

    def actor_features(self, online, target, obs, key=None, hparams=None):
        """The actor's input: the online encoder's z, no gradient."""
        return jax.lax.stop_gradient(self._embed(online, self._check_obs(obs, "obs"), None))
