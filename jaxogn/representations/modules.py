"""Flax modules of the representations: trunks, encoders, Gaussian heads, transition
and projection. Every Dense is ``jaxogn.nn.dense`` (orthogonal kernel, zero bias);
hidden layers before an activation use gain sqrt(2), layers feeding LayerNorm / tanh /
an output use gain 1. LayerNorms use PyTorch's epsilon 1e-5; LeakyReLU uses slope 0.01
(flax and PyTorch).
"""

from __future__ import annotations

import distrax
import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxogn.nn import dense

LAYER_NORM_EPS = 1e-5
#: flax's ``nn.leaky_relu`` slope, as ``Trunk`` uses it.
LEAKY_SLOPE = 0.01


def export_trunk(graph, p: dict) -> None:
    """``Trunk``'s layers (params ``p``, the encoder's ``Trunk_0``) into an export
    graph (``jaxogn.export.PolicyGraph``)."""
    for i in range(2):
        graph.dense(f"repr/encoder/Trunk_0/Dense_{i}", p[f"Dense_{i}"])
        graph.add("leaky_relu", slope=LEAKY_SLOPE)


def export_det_encoder(graph, p: dict) -> None:
    """``DetEncoder``'s layers (its params ``p``) into an export graph."""
    export_trunk(graph, p["Trunk_0"])
    graph.dense("repr/encoder/Dense_0", p["Dense_0"])
    graph.layer_norm("repr/encoder/LayerNorm_0", p["LayerNorm_0"], LAYER_NORM_EPS)
    graph.add("tanh")


class Trunk(nn.Module):
    """Dense(hidden) - LeakyReLU - Dense(latent) - LeakyReLU: (..., n) -> (..., latent)."""

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        x = nn.leaky_relu(dense(self.hidden)(x))
        return nn.leaky_relu(dense(self.latent)(x))


class DetEncoder(nn.Module):
    """AmelPredDet (and SPR) encoder: Trunk - Dense(latent) - LayerNorm - tanh.

    (..., n) -> z (..., latent) in (-1, 1).
    """

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, obs: jnp.ndarray) -> jnp.ndarray:
        x = dense(self.latent, 1.0)(Trunk(self.hidden, self.latent)(obs))
        return jnp.tanh(nn.LayerNorm(epsilon=LAYER_NORM_EPS)(x))


class GaussianHead(nn.Module):
    """Dense(2 latent) split into mu and s, each with its own LayerNorm.
    (..., m) -> (mu, softplus(s)), each (..., latent); the caller adds the floor
    ``min_std`` to get sigma (a per-run value in a sweep, so not a module field)."""

    latent: int

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        mu, s = jnp.split(dense(2 * self.latent, 1.0)(x), 2, axis=-1)
        mu = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="mu_norm")(mu)
        s = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="sigma_norm")(s)
        return mu, jax.nn.softplus(s)


class StoEncoder(nn.Module):
    """AmelPredSto encoder: Trunk - GaussianHead over the pre-tanh latent.

    (..., n) -> (mu, softplus(s)), each (..., latent) (sigma without its floor).
    """

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, obs: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        return GaussianHead(self.latent)(Trunk(self.hidden, self.latent)(obs))


class Transition(nn.Module):
    """Latent transition on concat(z, a): Dense(hidden) - LeakyReLU - Dense(latent)
    [- LayerNorm] - tanh. (..., latent + |A|) -> (..., latent)."""

    hidden: int
    latent: int
    layer_norm: bool = True

    @nn.compact
    def __call__(self, za: jnp.ndarray) -> jnp.ndarray:
        x = dense(self.latent, 1.0)(nn.leaky_relu(dense(self.hidden)(za)))
        if self.layer_norm:
            x = nn.LayerNorm(epsilon=LAYER_NORM_EPS)(x)
        return jnp.tanh(x)


class Projection(nn.Module):
    """Dense(hidden) - LeakyReLU - Dense(latent) - tanh: AmelPredDet's projection to
    z_hat' and SPR's projection head. (..., latent) -> (..., latent)."""

    hidden: int
    latent: int

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        return jnp.tanh(dense(self.latent, 1.0)(nn.leaky_relu(dense(self.hidden)(x))))


def gaussian_sample(mu: jnp.ndarray, sigma: jnp.ndarray, key: jax.Array) -> jnp.ndarray:
    """Reparameterised sample mu + sigma * eps of the diagonal Normal (distrax)."""
    return distrax.MultivariateNormalDiag(mu, sigma).sample(seed=key)
