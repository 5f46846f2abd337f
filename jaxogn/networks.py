"""Shared Flax building blocks: Dense layers with orthogonal kernels and zero biases."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

HIDDEN_GAIN = float(np.sqrt(2.0))


def dense(features: int, gain: float = HIDDEN_GAIN, name: str | None = None) -> nn.Dense:
    """``nn.Dense`` with an orthogonal kernel of ``gain`` and a zero bias."""
    return nn.Dense(
        features,
        kernel_init=nn.initializers.orthogonal(gain),
        bias_init=nn.initializers.zeros,
        name=name,
    )


class MLP(nn.Module):
    """``hidden`` Dense + activation layers, then a linear Dense of ``out`` features.

    Input (..., n) -> output (..., out).
    """

    hidden: Sequence[int]
    out: int
    activation: Callable = nn.relu
    out_gain: float = 1.0

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        for width in self.hidden:
            x = self.activation(dense(width)(x))
        return dense(self.out, self.out_gain)(x)
