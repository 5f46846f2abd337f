"""Parameter pytrees as one flat buffer, for the updates that touch every parameter alike.

Adam's step and Polyak averaging are elementwise, so applied leaf by leaf they cost one
kernel per leaf. Raveled (the leaves concatenated, in ``jax.tree`` order) the same
arithmetic runs as one op on one array and is cut back into the pytree after; the
parameters stay pytrees in the state (checkpoints and every network's ``apply`` see the
same layout). Measured on the CPU's optimised HLO (BENCHMARKS.md, issue #33) this saves
no ops: cutting back costs one slice per leaf and per buffer. Kept on this branch for
the GPU's kernel count. Imports nothing of jaxogn.
"""

from __future__ import annotations

import optax
from jax.flatten_util import ravel_pytree


def ravel(tree):
    """(flat (P,) array of every leaf in ``jax.tree`` order, unravel: flat -> tree)."""
    return ravel_pytree(tree)


def polyak(online, target, tau):
    """SB3 convention ``target <- (1 - tau) * target + tau * online`` (optax's
    ``incremental_update``) over the flat buffers of two pytrees of one structure."""
    flat_online, _ = ravel(online)
    flat_target, unravel = ravel(target)
    return unravel(optax.incremental_update(flat_online, flat_target, tau))
