"""Circular, uniform-sampling replay buffer on the device, as a pytree.

    buffer = init(capacity, example)            # example: one unbatched transition
    buffer = add(buffer, transitions)           # n transitions, leading axis n (static)
    batch = sample(buffer, key, batch_size)     # uniform with replacement, written slots

The buffer state (stored arrays, write position, size) is a ``flax.struct`` dataclass
whose capacity is static metadata, so ``vmap`` over a leading seed axis gives every
seed its own buffer, and all three functions can be traced under ``jit``/``scan``.

Slots are written in order from 0 and wrap around, so the written slots are always
``[0, size)``; ``sample`` draws indices only there. Sampling an empty buffer is
rejected when ``size`` is concrete; under a trace it would return slot 0 (zeros),
which the train loop avoids by sampling only after ``learning_starts``.

Writes: one transition (n = 1) is a ``dynamic_update_slice`` at the write position,
which XLA performs in place inside a loop on every backend and which never has to
wrap (XLA's CPU pipeline turns a one-row scatter into the same op, seen in the
optimised HLO; the explicit path does not rely on that rewrite elsewhere). A batch
of n > 1 transitions may wrap around the end, so it is one scatter of n rows at
``(position + arange(n)) % capacity`` with unique, in-bounds indices (the hints let
XLA skip collision handling and bounds checks). A single slice of n rows would be
cheaper but is only correct when no add wraps, which the buffer cannot guarantee.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxogn.validation import concrete


@struct.dataclass
class ReplayBuffer:
    """Replay state of one seed (or, with a leading axis, of several).

    Attributes:
        data: name -> stored array of shape (capacity, ...) (unwritten slots are zero).
        position: next slot to write, int32 in [0, capacity).
        size: number of written slots, int32 in [0, capacity].
        capacity: number of slots (static).
    """

    data: dict[str, jnp.ndarray]
    position: jnp.ndarray
    size: jnp.ndarray
    capacity: int = struct.field(pytree_node=False)


def init(capacity: int, example: dict[str, jnp.ndarray]) -> ReplayBuffer:
    """An empty buffer of ``capacity`` slots shaped and typed like ``example``.

    Args:
        capacity: number of transitions kept (> 0).
        example: one unbatched transition, name -> array (e.g. obs (18,), action (4,),
            reward (), next_obs (18,), terminated ()).
    """
    if isinstance(capacity, bool) or not isinstance(capacity, int) or capacity <= 0:
        raise ValueError(f"replay capacity must be a positive int, got {capacity!r}")
    if not isinstance(example, dict) or not example:
        raise ValueError("replay example must be a non-empty dict of arrays")
    data = {
        name: jnp.zeros((capacity, *jnp.shape(x)), jnp.asarray(x).dtype)
        for name, x in example.items()
    }
    return ReplayBuffer(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32), capacity)


def add(buffer: ReplayBuffer, transitions: dict[str, jnp.ndarray]) -> ReplayBuffer:
    """Write ``n`` transitions (each array with leading axis n, 1 <= n <= capacity).

    The oldest slots are overwritten once the buffer is full. ``transitions`` must
    have the buffer's names, per-transition shapes and dtypes.
    """
    n = _batch_length(buffer, transitions)
    if n == 1:
        data = {
            name: jax.lax.dynamic_update_index_in_dim(
                stored, transitions[name][0], buffer.position, axis=0
            )
            for name, stored in buffer.data.items()
        }
    else:
        idx = (buffer.position + jnp.arange(n, dtype=jnp.int32)) % buffer.capacity
        data = {
            name: stored.at[idx].set(
                transitions[name], unique_indices=True, mode="promise_in_bounds"
            )
            for name, stored in buffer.data.items()
        }
    return buffer.replace(
        data=data,
        position=(buffer.position + n) % buffer.capacity,
        size=jnp.minimum(buffer.size + n, buffer.capacity),
    )


def sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> dict[str, jnp.ndarray]:
    """``batch_size`` transitions drawn uniformly with replacement from the written slots.

    Returns name -> array of shape (batch_size, ...).
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size <= 0:
        raise ValueError(f"replay batch_size must be a positive int, got {batch_size!r}")
    size = concrete(buffer.size)
    if size is not None and np.any(size == 0):
        raise ValueError("cannot sample from an empty replay buffer")
    idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return {name: stored[idx] for name, stored in buffer.data.items()}


def _batch_length(buffer: ReplayBuffer, transitions: dict[str, jnp.ndarray]) -> int:
    """The static batch length n of ``transitions``, after checking them against ``buffer``."""
    if not isinstance(transitions, dict) or set(transitions) != set(buffer.data):
        got = sorted(transitions) if isinstance(transitions, dict) else type(transitions)
        raise ValueError(f"replay add expects keys {sorted(buffer.data)}, got {got}")
    lengths = {name: jnp.shape(x)[0] if jnp.ndim(x) else None for name, x in transitions.items()}
    n = next(iter(lengths.values()))
    if n is None or any(v != n for v in lengths.values()):
        raise ValueError(f"replay add needs one shared leading batch axis, got lengths {lengths}")
    if n < 1 or n > buffer.capacity:
        raise ValueError(
            f"replay add of {n} transitions needs 1 <= n <= capacity {buffer.capacity}"
        )
    for name, stored in buffer.data.items():
        x = transitions[name]
        if jnp.shape(x)[1:] != stored.shape[1:] or jnp.result_type(x) != stored.dtype:
            raise ValueError(
                f"replay {name!r} must be (n, *{stored.shape[1:]}) {stored.dtype}, "
                f"got {jnp.shape(x)} {jnp.result_type(x)}"
            )
    return n
