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


def _dense_layers(params: dict, path: tuple = ()):
    """(path, layer) of every Dense layer ({'kernel', 'bias'} with a kernel of ndim >= 2,
    leading axes batched: the twin critics) in a Flax parameter tree, in order."""
    if "kernel" in params and "bias" in params and params["kernel"].ndim >= 2:
        yield path, params
        return
    for name, sub in params.items():
        if isinstance(sub, dict):
            yield from _dense_layers(sub, (*path, name))


def _replace(params: dict, path: tuple, layer: dict) -> dict:
    if not path:
        return {**params, **layer}
    return {**params, path[0]: _replace(params[path[0]], path[1:], layer)}


def _redraw(key, params: dict, draw) -> dict:
    """``params`` with every Dense layer ``draw(key, kernel shape (fan_in, fan_out))``
    -> (kernel, bias), one key per layer and per leading (batched) index."""
    for i, (path, layer) in enumerate(list(_dense_layers(params))):
        shape = layer["kernel"].shape
        batch = int(np.prod(shape[:-2]))
        keys = jax.random.split(jax.random.fold_in(key, i), batch)
        drawn = [draw(k, shape[-2:]) for k in keys]
        kernel = jnp.stack([d[0] for d in drawn]).reshape(shape)
        bias = jnp.stack([d[1] for d in drawn]).reshape(layer["bias"].shape)
        params = _replace(params, path, {"kernel": kernel, "bias": bias})
    return params


def torch_linear_init(key, params: dict) -> dict:
    """Every Dense layer as PyTorch's ``nn.Linear`` initialises it (SB3's actors and
    critics): kernel and bias uniform in ``+-1 / sqrt(fan_in)`` (variance
    ``1 / (3 fan_in)``), other parameters (LayerNorm) unchanged."""

    def draw(k, shape):
        bound = 1.0 / np.sqrt(shape[0])
        kk, kb = jax.random.split(k)
        kernel = jax.random.uniform(kk, shape, jnp.float32, -bound, bound)
        return kernel, jax.random.uniform(kb, shape[1:], jnp.float32, -bound, bound)

    return _redraw(key, params, draw)


def orthogonal_unit_init(key, params: dict) -> dict:
    """Every Dense layer with an orthogonal kernel of gain 1 and a zero bias (the
    authors' ``weight_init`` of their SRL networks), other parameters unchanged."""
    init = orthogonal(1.0)
    return _redraw(key, params, lambda k, shape: (init(k, shape), jnp.zeros(shape[1:])))
