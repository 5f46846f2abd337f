"""Shared Flax building blocks: Dense layers with orthogonal kernels and zero biases."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

HIDDEN_GAIN = float(np.sqrt(2.0))


def orthogonal(gain: float = 1.0):
    """Flax's orthogonal initializer whose batched (vmapped) form draws the matrices one
    after another on the CPU.

    Under ``vmap`` (seeds, twin critics) the QR factorisation becomes one batched LAPACK
    call, which jaxlib's CPU runtime splits over its intra-op thread pool; on a small
    machine that pool can deadlock (workers waiting on tasks queued behind themselves;
    seen on 2 cores). A sequential ``lax.map`` draws the very same matrices (one
    initialisation costs a few milliseconds). Other backends keep the batched QR.
    """
    base = nn.initializers.orthogonal(gain)

    def init(key, shape, dtype=jnp.float32):
        @jax.custom_batching.custom_vmap
        def draw(key):
            return base(key, shape, dtype)

        @draw.def_vmap
        def draw_batched(axis_size, in_batched, key):
            if jax.default_backend() == "cpu":
                return jax.lax.map(draw, key), True
            return jax.vmap(lambda k: base(k, shape, dtype))(key), True

        return draw(key)

    return init


def dense(features: int, gain: float = HIDDEN_GAIN, name: str | None = None) -> nn.Dense:
    """``nn.Dense`` with an orthogonal kernel of ``gain`` and a zero bias."""
    return nn.Dense(
        features,
        kernel_init=orthogonal(gain),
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
