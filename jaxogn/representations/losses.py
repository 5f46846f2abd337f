"""The representation losses on plain arrays: InfoNCE (AmelPredDet), the diagonal
Gaussian KL (AmelPredSto), SPR's normalised L2 and TD3-Ni's squared L2.

Shapes: ``B`` batch, ``d`` latent size.
"""

from __future__ import annotations

import distrax
import jax
import jax.numpy as jnp

#: Norm floor of SPR's normalisation (as SPR's ``F.normalize(..., eps=1e-3)``).
SPR_NORM_EPS = 1e-3
#: Norm floor of InfoNCE's L2 normalisation (only guards an all-zero vector).
INFONCE_NORM_EPS = 1e-8


def l2_normalise(x: jnp.ndarray, eps: float) -> jnp.ndarray:
    """``x / max(||x||, eps)`` over the last axis; finite gradient at x = 0."""
    sq = jnp.sum(jnp.square(x), axis=-1, keepdims=True)
    return x * jax.lax.rsqrt(jnp.maximum(sq, eps**2))


def info_nce(
    queries: jnp.ndarray, keys: jnp.ndarray, temperature: float
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """InfoNCE with in-batch negatives; both sides L2-normalised.

    queries, keys: (B, d); the positive key of query i is keys[i]. Logits
    ``q k^T / temperature`` (B, B), labels the diagonal. Returns (mean cross-entropy,
    top-1 accuracy of the positive), both scalars.
    """
    q = l2_normalise(queries, INFONCE_NORM_EPS)
    k = l2_normalise(keys, INFONCE_NORM_EPS)
    logits = q @ k.T / temperature
    log_probs = jax.nn.log_softmax(logits, axis=-1)
    loss = -jnp.mean(jnp.diagonal(log_probs))
    accuracy = jnp.mean(jnp.argmax(logits, axis=-1) == jnp.arange(logits.shape[0]))
    return loss, accuracy


def diagonal_gaussian_kl(
    mu_p: jnp.ndarray, sigma_p: jnp.ndarray, mu_q: jnp.ndarray, sigma_q: jnp.ndarray
) -> jnp.ndarray:
    """KL(N(mu_p, sigma_p) || N(mu_q, sigma_q)) for diagonal Gaussians, summed over the
    last axis: (..., d) -> (...)."""
    p = distrax.MultivariateNormalDiag(mu_p, sigma_p)
    return p.kl_divergence(distrax.MultivariateNormalDiag(mu_q, sigma_q))


def normalised_l2(targets: jnp.ndarray, predictions: jnp.ndarray) -> jnp.ndarray:
    """The spec's SPR loss: 2 sum_d (n(y) - n(y_hat))^2 with n = ``l2_normalise(., 1e-3)``,
    mean over the batch. Equals 4 - 4 cos(y, y_hat) for vectors longer than 1e-3 (twice
    the normalised MSE of SPR's own code). (B, d) -> ()."""
    diff = l2_normalise(targets, SPR_NORM_EPS) - l2_normalise(predictions, SPR_NORM_EPS)
    return 2.0 * jnp.mean(jnp.sum(jnp.square(diff), axis=-1))


def squared_l2(predictions: jnp.ndarray, targets: jnp.ndarray) -> jnp.ndarray:
    """TD3-Ni's ZP loss: sum_d (z_hat - z)^2, mean over the batch. (B, d) -> ()."""
    return jnp.mean(jnp.sum(jnp.square(predictions - targets), axis=-1))
