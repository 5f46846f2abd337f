"""The optimiser the algorithms declare (Adam) and the step the agent applies with it.

Imports nothing of jaxogn: the algorithms (``dqn``, ``td3``, ``sac``) name their
optimisers here, and the agent (``base``) applies them.
"""

from __future__ import annotations

import optax


def adam(lr, max_grad_norm: float | None = None) -> optax.GradientTransformation:
    """Adam, optionally after global-norm clipping; ``lr`` may be traced (a per-run
    leaf: Adam's state does not depend on it)."""
    if max_grad_norm is None:
        return optax.adam(lr)
    return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr))


def apply(tx: optax.GradientTransformation, grads, opt_state, params):
    """One optimiser step: (new params, new optimiser state)."""
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), opt_state
