"""Will the run fit? The train state's size from the config, before anything compiles.

A run's memory is dominated by its state: per run (seed, or seed of a sweep point) a
replay buffer of ``buffer_capacity`` transitions, the networks' parameters and their
optimiser moments, the envs' states. ``state_bytes`` sizes one run abstractly
(``jax.eval_shape``: no array is made, whatever the run count); ``check_fits`` refuses
a run whose state, twice over (a block's input and output), exceeds the memory of its
devices (or, on the CPU, the host's RAM).
"""

from __future__ import annotations

import os

import jax

from jaxogn.config import ConfigError


def _bytes(tree) -> int:
    """Bytes of the arrays (or ``ShapeDtypeStruct``) of ``tree``."""
    return sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(tree))


def state_bytes(trainer) -> dict[str, int]:
    """Bytes of one run's state by part: 'buffer' (replay), 'agent' (parameters and
    optimiser state), 'other' (env states, observations, key)."""
    seed = jax.eval_shape(trainer.init_seed, jax.ShapeDtypeStruct((2,), "uint32"))
    buffer, agent = _bytes(seed.buffer), _bytes(seed.agent)
    return {"buffer": buffer, "agent": agent, "other": _bytes(seed) - buffer - agent}


def device_bytes(devices) -> tuple[int, str] | None:
    """(bytes, what) of the memory ``devices`` offer: the sum of their ``bytes_limit``
    where JAX reports it (GPUs, TPUs), else the host's physical RAM; None if unknown."""
    limits = []
    for device in devices:
        stats = device.memory_stats() if hasattr(device, "memory_stats") else None
        if not stats or "bytes_limit" not in stats:
            break
        limits.append(stats["bytes_limit"])
    else:
        return sum(limits), f"{len(limits)} x {devices[0].device_kind}"
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"), "this host's RAM"
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(n: float) -> str:
    """'512 B', '3.2 MB', '1.5 GB', '1010 TB' (decimal units)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            x = n / size
            return f"{x:.3g} {unit}" if x < 1000 else f"{x:.0f} {unit}"
    return f"{n:.0f} B"


def check_fits(trainer) -> None:
    """``ConfigError`` (one line) when twice the state of all ``padded_runs`` runs
    exceeds the devices' memory (see module docstring)."""
    available = device_bytes(list(trainer.layout.mesh.devices.flat))
    if available is None:
        return
    limit, where = available
    per_run = state_bytes(trainer)
    runs = trainer.layout.padded_runs
    need = 2 * runs * sum(per_run.values())
    if need <= limit:
        return
    parts = ", ".join(f"{k} {format_bytes(v)}" for k, v in per_run.items())
    raise ConfigError(
        f"this run needs about {format_bytes(need)} ({runs} runs x "
        f"{format_bytes(sum(per_run.values()))} of state ({parts}), twice) but {where} has "
        f"{format_bytes(limit)}; use fewer --seeds or a smaller --buffer-size"
    )
