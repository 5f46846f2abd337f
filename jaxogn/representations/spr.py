"""Vector SPR (Schwarzer et al. 2020), the paper's baseline with TD3 and SAC."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from jaxogn.nn import dense
from jaxogn.representations.base import LatentRepresentation
from jaxogn.representations.losses import normalised_l2
from jaxogn.representations.modules import DetEncoder, Projection, Transition, export_det_encoder


@dataclasses.dataclass(frozen=True)
class SPR(LatentRepresentation):
    """Vector SPR: Det encoder, projection head shared by both branches, transition
    without LayerNorm, online-only prediction; one-step normalised L2 against the
    target encoder + target projection of o'."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder", "projection")

    def _modules(self):
        c = self.config
        return {
            "encoder": (DetEncoder(c.hidden_dim, c.latent_dim), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim, layer_norm=False),
                c.latent_dim + self.action_dim,
            ),
            "projection": (Projection(c.hidden_dim, c.latent_dim), c.latent_dim),
            "prediction": (dense(c.latent_dim, 1.0), c.latent_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        z = self._embed(online, obs, None)
        h = self._apply("transition", online, jnp.concatenate([z, action], -1))
        y_hat = self._apply("prediction", online, self._apply("projection", online, h))
        y = self._apply("projection", target, self._embed(target, next_obs, None))
        loss = normalised_l2(jax.lax.stop_gradient(y), y_hat)
        return z, loss, {}

    def export_encoder(self, graph, encoder):
        """AmelPredDet's encoder: Trunk, Dense, LayerNorm, tanh."""
        export_det_encoder(graph, encoder)
