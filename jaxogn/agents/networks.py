"""Actor and critic networks of DQN, TD3 and SAC (Flax), all on features ``z``.

``z`` is the observation itself (no representation) or a learned latent. Twin
critics are one ``nn.vmap``-ed module, so both Q networks run as one batched matmul.
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxogn.nn import MLP


class QNetwork(nn.Module):
    """DQN Q-values: z (..., n) -> (..., num_actions)."""

    hidden: Sequence[int]
    num_actions: int

    @nn.compact
    def __call__(self, z):
        return MLP(self.hidden, self.num_actions)(z)


class Critic(nn.Module):
    """Q(z, a): (..., n), (..., A) -> (...,)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, z, action):
        return MLP(self.hidden, 1)(jnp.concatenate([z, action], axis=-1))[..., 0]


class TwinCritic(nn.Module):
    """Two independent critics stacked on a leading axis: -> (2, ...)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, z, action):
        twin = nn.vmap(
            Critic,
            variable_axes={"params": 0},
            split_rngs={"params": True},
            in_axes=None,
            out_axes=0,
            axis_size=2,
        )
        return twin(self.hidden, name="twin")(z, action)


class DeterministicActor(nn.Module):
    """TD3 policy: z (..., n) -> action (..., A) in [-1, 1]."""

    hidden: Sequence[int]
    action_dim: int

    @nn.compact
    def __call__(self, z):
        return jnp.tanh(MLP(self.hidden, self.action_dim)(z))


class GaussianActor(nn.Module):
    """SAC policy head: z -> (mean, log_std) of the pre-tanh Gaussian, (..., A) each.

    ``log_std`` is clipped to ``[log_std_min, log_std_max]`` (SB3: [-20, 2]).
    """

    hidden: Sequence[int]
    action_dim: int
    log_std_min: float = -20.0
    log_std_max: float = 2.0

    @nn.compact
    def __call__(self, z):
        out = MLP(self.hidden, 2 * self.action_dim)(z)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


def tanh_gaussian_sample(mean, log_std, key):
    """Reparameterised tanh-squashed sample and its log-probability.

    Returns:
        (action (..., A) in (-1, 1), log_prob (...,) with the tanh correction
        ``log(1 - tanh(u)^2)`` computed stably as ``2 (log 2 - u - softplus(-2u))``).
    """
    std = jnp.exp(log_std)
    u = mean + std * jax.random.normal(key, mean.shape)
    gauss = -0.5 * (((u - mean) / std) ** 2 + 2 * log_std + jnp.log(2 * jnp.pi))
    correction = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.tanh(u), jnp.sum(gauss - correction, axis=-1)
