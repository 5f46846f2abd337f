"""Checks for parameter objects, run when a params object is built.

``flax.struct`` dataclasses are rebuilt by JAX with tracers or placeholder leaves
(under ``jit``/``vmap``/``tree_map``); the checks below only judge concrete numbers, so
a bad value fails loudly at construction and a traced value passes through.
"""

from __future__ import annotations

import jax
import numpy as np


def concrete(value) -> np.ndarray | None:
    """``value`` as a NumPy array when it is a concrete number (or array), else None."""
    if isinstance(value, bool | int | float | np.generic | np.ndarray):
        return np.asarray(value)
    if isinstance(value, tuple | list):
        parts = [concrete(v) for v in value]
        return None if any(p is None for p in parts) else np.asarray(parts)
    if isinstance(value, jax.Array) and not isinstance(value, jax.core.Tracer):
        try:
            return np.asarray(value)
        except Exception:  # noqa: BLE001 - abstract or deleted arrays are not concrete
            return None
    return None


def require(name: str, value, ok, what: str) -> None:
    """Raise ``ValueError`` when the concrete ``value`` fails ``ok`` (NaN always fails)."""
    arr = concrete(value)
    if arr is None or arr.dtype == object:
        return
    if np.issubdtype(arr.dtype, np.number) and np.any(np.isnan(arr)):
        raise ValueError(f"{name} must be {what}, got NaN")
    if arr.size == 0 and arr.ndim < 2:
        raise ValueError(f"{name} must be {what}, got an empty value")
    if not np.all(ok(arr)):
        got = repr(value) if arr.ndim <= 1 and arr.size <= 8 else f"an array of shape {arr.shape}"
        raise ValueError(f"{name} must be {what}, got {got}")


def require_positive(name: str, value) -> None:
    require(name, value, lambda a: a > 0, "> 0")


def require_nonnegative(name: str, value) -> None:
    require(name, value, lambda a: a >= 0, ">= 0")


def require_choice(name: str, value, choices) -> None:
    """Raise when a static (string) option is not one of ``choices``."""
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(map(str, choices))}")
