"""The optimiser the algorithms declare (Adam) and the step the agent applies with it.

Imports only ``jaxogn.flat``: the algorithms (``dqn``, ``td3``, ``sac``) name their
optimisers here, and the agent (``base``) applies them, on each group's flat buffer.
"""

from __future__ import annotations

import jax
import optax

from jaxogn.flat import ravel


def adam(lr, max_grad_norm: float | None = None) -> optax.GradientTransformation:
    """Adam, optionally after global-norm clipping; ``lr`` may be traced (a per-run
    leaf: Adam's state does not depend on it)."""
    if max_grad_norm is None:
        return optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr))


def apply(tx: optax.GradientTransformation, grads, opt_state, params):
    """One optimiser step: (new params, new optimiser state).

    ``tx`` (elementwise per parameter, after a global norm) runs on the flat buffers of
    ``params`` and ``grads`` (``jaxogn.flat``): a few ops instead of a few per leaf.
    ``opt_state`` is ``tx.init(params)``: its subtrees shaped like ``params`` (Adam's
    moments) are raveled for the step and cut back after, so it keeps its layout
    (checkpoints of the per-leaf step restore as they are)."""
    structure = jax.tree.structure(params)
    if structure.num_leaves <= 1:
        updates, opt_state = tx.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state
    shaped = lambda node: jax.tree.structure(node) == structure
    flat_params, unravel = ravel(params)
    flat_state = jax.tree.map(lambda x: ravel(x)[0] if shaped(x) else x, opt_state, is_leaf=shaped)
    updates, flat_state = tx.update(ravel(grads)[0], flat_state, flat_params)
    opt_state = jax.tree.map(
        lambda old, new: unravel(new) if shaped(old) else new, opt_state, flat_state, is_leaf=shaped
    )
    return unravel(optax.apply_updates(flat_params, updates)), opt_state
