"""AmelPred, the paper's self-predictive representation (Det and Sto).

AmelPredDet: deterministic encoder, latent transition and projection; InfoNCE between
the projected prediction z_hat' and the target encoder's z' (in-batch negatives).
AmelPredSto: Gaussian encoder and projection; KL(target encoder(o') || projection).
Both implement ``jaxogn.representations.base.Representation``, so any agent composes
them (``jaxogn.agents.registry.make_representation``, from its declaration
in ``jaxogn.kinds``).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax
import jax.numpy as jnp

from jaxogn.representations.base import LatentRepresentation
from jaxogn.representations.losses import diagonal_gaussian_kl, info_nce
from jaxogn.representations.modules import (
    LAYER_NORM_EPS,
    DetEncoder,
    GaussianHead,
    Projection,
    StoEncoder,
    Transition,
    export_det_encoder,
    export_trunk,
    gaussian_sample,
)


@dataclasses.dataclass(frozen=True)
class AmelPredDet(LatentRepresentation):
    """AmelPredDet: deterministic encoder, transition, projection; InfoNCE between the
    projected z_hat' (keys) and the target encoder's z' (queries)."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        return {
            "encoder": (DetEncoder(c.hidden_dim, c.latent_dim), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim),
                c.latent_dim + self.action_dim,
            ),
            "projection": (Projection(c.hidden_dim, c.latent_dim), c.latent_dim),
        }

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        z = self._embed(online, obs, None)
        h = self._apply("transition", online, jnp.concatenate([z, action], -1))
        z_hat = self._apply("projection", online, h)
        z_next = jax.lax.stop_gradient(self._embed(target, next_obs, None))
        loss, accuracy = info_nce(z_next, z_hat, self.config.temperature)
        return z, loss, {"repr_accuracy": accuracy}

    def export_encoder(self, graph, encoder):
        """LayerNorm-tanh latent: Trunk, Dense, LayerNorm, tanh."""
        export_det_encoder(graph, encoder)


@dataclasses.dataclass(frozen=True)
class AmelPredSto(LatentRepresentation):
    """AmelPredSto: Gaussian encoder; the reparameterised pre-tanh sample feeds the
    transition, whose Gaussian projection is matched to the target encoder's
    distribution of o' by KL(target || projection)."""

    _target_names: ClassVar[tuple[str, ...]] = ("encoder",)

    def _modules(self):
        c = self.config
        return {
            "encoder": (StoEncoder(c.hidden_dim, c.latent_dim), self.obs_dim),
            "transition": (
                Transition(c.hidden_dim, c.latent_dim),
                c.latent_dim + self.action_dim,
            ),
            "projection": (GaussianHead(c.latent_dim), c.latent_dim),
        }

    def export_encoder(self, graph, encoder):
        """tanh(mu): Trunk, the Gaussian head's mu columns and their LayerNorm, tanh."""
        export_trunk(graph, encoder["Trunk_0"])
        head = encoder["GaussianHead_0"]
        graph.dense("repr/encoder/GaussianHead_0/Dense_0 [mu]", head["Dense_0"], self.latent_dim)
        graph.layer_norm("repr/encoder/GaussianHead_0/mu_norm", head["mu_norm"], LAYER_NORM_EPS)
        graph.add("tanh")

    def _min_std(self, hparams: dict | None):
        """sigma's floor: the run's ``repr_min_std`` (traced in a sweep), else the config's."""
        return self.config.min_std if hparams is None else hparams["repr_min_std"]

    def _sample_weight(self, hparams: dict | None):
        """1 (targets are samples) or 0 (the mean): the run's ``repr_target_sample``
        (traced in a sweep), else the config's ``target_sample``."""
        return (
            float(self.config.target_sample) if hparams is None else hparams["repr_target_sample"]
        )

    def _distribution(self, params, obs, hparams=None, name="encoder"):
        """(mu, sigma) of module ``name`` (the encoder, or the projection) at ``obs``."""
        mu, scale = self._apply(name, params, obs)
        return mu, scale + self._min_std(hparams)

    def _embed(self, params, obs, key, hparams=None):
        mu, sigma = self._distribution(params, obs, hparams)
        return jnp.tanh(mu if key is None else gaussian_sample(mu, sigma, key))

    def target_features(self, online, target, obs, key=None, hparams=None):
        """tanh(mu + w sigma eps) of the target encoder, no gradient: w = 1 (a sample,
        sb3-srl's ``target_forward_z`` default) or 0 (tanh(mu), exactly) from
        ``target_sample``; deterministic without a key."""
        mu, sigma = self._distribution(target, self._check_obs(obs, "obs"), hparams)
        if key is not None:
            mu = gaussian_sample(mu, self._sample_weight(hparams) * sigma, key)
        return jax.lax.stop_gradient(jnp.tanh(mu))

    def _forward(self, online, target, obs, action, next_obs, key, hparams=None):
        if key is None:
            raise ValueError("amelpred-sto's forward samples the encoder: pass a PRNG key")
        mu, sigma = self._distribution(online, obs, hparams)
        u = gaussian_sample(mu, sigma, key)
        h = self._apply("transition", online, jnp.concatenate([u, action], -1))
        mu_hat, sigma_hat = self._distribution(online, h, hparams, "projection")
        mu_next, sigma_next = jax.lax.stop_gradient(self._distribution(target, next_obs, hparams))
        loss = jnp.mean(diagonal_gaussian_kl(mu_next, sigma_next, mu_hat, sigma_hat))
        metrics = {"repr_sigma": jnp.mean(sigma), "repr_sigma_min": jnp.min(sigma), "repr_kl": loss}
        own = gaussian_sample(mu, sigma, jax.random.fold_in(key, 1))
        critic_u = jnp.where(self._separate_samples(hparams) > 0.5, own, u)
        return jnp.tanh(critic_u), loss, metrics

    def _separate_samples(self, hparams: dict | None):
        """1 (the critic's z is a sample of its own) or 0 (the loss's sample): the run's
        ``repr_separate_samples`` (traced in a sweep), else the config's."""
        if hparams is None:
            return float(self.config.separate_samples)
        return hparams["repr_separate_samples"]
