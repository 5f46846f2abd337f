"""The flat-buffer updates (``jaxogn.flat``, ``jaxogn.agents.optim.apply``) against
their leaf-by-leaf forms: the same values, and an optimiser state of the same layout
(so checkpoints written by the leaf-by-leaf step restore)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from jaxogn.agents.optim import adam, apply
from jaxogn.flat import polyak, ravel


def _tree(key):
    """A parameter pytree of several shapes (a Dense layer, a LayerNorm, a scalar)."""
    k = jax.random.split(key, 4)
    return {
        "dense": {"kernel": jax.random.normal(k[0], (7, 5)), "bias": jax.random.normal(k[1], (5,))},
        "norm": {"scale": jax.random.normal(k[2], (5,))},
        "log_alpha": jax.random.normal(k[3], ()),
    }


def test_ravel_is_every_leaf_in_tree_order_and_back():
    tree = _tree(jax.random.PRNGKey(0))
    flat, unravel = ravel(tree)
    assert flat.shape == (7 * 5 + 5 + 5 + 1,)
    np.testing.assert_array_equal(
        flat, jnp.concatenate([jnp.ravel(x) for x in jax.tree.leaves(tree)])
    )
    for a, b in zip(jax.tree.leaves(unravel(flat)), jax.tree.leaves(tree), strict=True):
        np.testing.assert_array_equal(a, b)


def test_flat_polyak_is_the_leaf_by_leaf_update_bit_for_bit():
    online, target = _tree(jax.random.PRNGKey(1)), _tree(jax.random.PRNGKey(2))
    want = jax.jit(optax.incremental_update)(online, target, 0.005)
    got = jax.jit(polyak)(online, target, 0.005)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("max_grad_norm", [None, 0.5])
def test_flat_adam_keeps_the_state_layout_and_the_leaf_by_leaf_values(max_grad_norm):
    """50 steps on random gradients: XLA's algebraic simplifier may order the bias
    correction's division differently for one long array than for many short ones, so
    values agree to float32 round-off, not bit for bit."""
    tx = adam(3e-4, max_grad_norm)
    params = _tree(jax.random.PRNGKey(3))

    def steps(step):
        def body(carry, key):
            p, s = carry
            g = jax.tree.map(lambda x: jax.random.normal(key, x.shape), p)
            return step(g, s, p), None

        return jax.lax.scan(
            body, (params, tx.init(params)), jax.random.split(jax.random.key(4), 50)
        )[0]

    def per_leaf(g, s, p):
        updates, s = tx.update(g, s, p)
        return optax.apply_updates(p, updates), s

    want = jax.jit(lambda: steps(per_leaf))()
    got = jax.jit(lambda: steps(lambda g, s, p: apply(tx, g, s, p)))()
    assert jax.tree.structure(got) == jax.tree.structure(want)
    for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7)


def test_a_single_leaf_steps_as_it_is():
    tx = adam(1e-3)
    p = jnp.asarray(0.3)
    s = tx.init(p)
    got, _ = apply(tx, jnp.asarray(2.0), s, p)
    updates, _ = tx.update(jnp.asarray(2.0), s, p)
    np.testing.assert_array_equal(got, optax.apply_updates(p, updates))
