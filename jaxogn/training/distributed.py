"""Devices and hosts: the run axis sharded over a mesh of all visible devices.

Every run of a compiled program (seeds x sweep values) is one slice of the leading
axis of ``TrainState.seeds``. That axis is sharded over a 1-D ``jax.sharding.Mesh``
named ``runs`` (``NamedSharding(mesh, P("runs"))``); the unbatched iteration counter,
the chunk logs and the evaluation results are replicated. With N runs on D devices
the axis is padded to a multiple of D with extra runs that never reach any output.

Several hosts join through ``jax.distributed`` (``initialize_distributed``); the mesh
then spans every process's devices, each process computes its own runs, and only
process 0 (``is_writer``) writes files, except orbax checkpoints, which every process
saves together (each writes its own shards).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxogn.config import ConfigError

#: The mesh axis of runs.
RUNS = "runs"
#: Explicit multi-process launch: all three must be set (JAX itself reads the first).
COORDINATOR, NUM_PROCESSES, PROCESS_ID = (
    "JAX_COORDINATOR_ADDRESS",
    "JAX_NUM_PROCESSES",
    "JAX_PROCESS_ID",
)


def distributed_args(environ: Mapping[str, str]) -> dict | None:
    """Arguments of ``jax.distributed.initialize`` for this environment, or None when
    it describes a single process.

    - ``JAX_COORDINATOR_ADDRESS`` (host:port of process 0) with ``JAX_NUM_PROCESSES``
      and ``JAX_PROCESS_ID``: exactly those.
    - a job step of several tasks launched by ``srun`` (``SLURM_STEP_NUM_TASKS`` > 1)
      or by Open MPI's ``mpirun`` (``OMPI_COMM_WORLD_SIZE`` > 1): ``{}``, JAX's own
      cluster detection. (``SLURM_NTASKS`` alone is also set in a batch script that
      runs one process, so it does not count.)

    Raises ``ConfigError`` (one line) on an incomplete or malformed explicit launch.
    """
    if environ.get(COORDINATOR):
        missing = [v for v in (NUM_PROCESSES, PROCESS_ID) if not environ.get(v)]
        if missing:
            raise ConfigError(f"{COORDINATOR} is set but {' and '.join(missing)} is not")
        try:
            n, i = int(environ[NUM_PROCESSES]), int(environ[PROCESS_ID])
        except ValueError:
            raise ConfigError(
                f"{NUM_PROCESSES} and {PROCESS_ID} must be integers, got "
                f"{environ[NUM_PROCESSES]!r} and {environ[PROCESS_ID]!r}"
            ) from None
        if not 0 <= i < n:
            raise ConfigError(f"need 0 <= {PROCESS_ID} < {NUM_PROCESSES}, got {i} and {n}")
        return {"coordinator_address": environ[COORDINATOR], "num_processes": n, "process_id": i}
    for count in ("SLURM_STEP_NUM_TASKS", "OMPI_COMM_WORLD_SIZE"):
        if environ.get(count, "1").isdigit() and int(environ.get(count, "1")) > 1:
            return {}
    return None


def initialize_distributed(environ: Mapping[str, str] | None = None) -> bool:
    """Join the multi-process job the environment describes (see ``distributed_args``);
    a no-op for a single process or when already joined. Must run before any other
    JAX call. Returns whether this process is part of a multi-process job."""
    if jax.distributed.is_initialized():
        return True
    args = distributed_args(os.environ if environ is None else environ)
    if args is None:
        return False
    try:
        jax.distributed.initialize(**args)
    except RuntimeError as e:
        raise RuntimeError(f"cannot join the multi-process job: {e}") from None
    return True


def make_mesh(devices: int | None = None) -> Mesh:
    """A 1-D ``runs`` mesh of the first ``devices`` devices (None: all, over every
    process). On several processes the mesh must hold every device."""
    available = jax.devices()
    if devices is None:
        devices = len(available)
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ConfigError(f"devices must be a positive integer, got {devices!r}")
    if devices > len(available):
        raise ConfigError(
            f"asked for {devices} devices but only {len(available)} are visible "
            f"({available[0].platform})"
        )
    if jax.process_count() > 1 and devices != len(available):
        raise ConfigError(
            f"on {jax.process_count()} processes every device takes part: "
            f"devices must be {len(available)} (or unset), got {devices}"
        )
    return Mesh(np.asarray(available[:devices]), (RUNS,))


def default_mesh() -> Mesh:
    """The mesh of the default device alone (unsharded library use)."""
    return Mesh(np.asarray(jax.devices()[:1]), (RUNS,))


def padded(runs: int, mesh: Mesh) -> int:
    """``runs`` rounded up to a multiple of the mesh's device count."""
    return -(-runs // mesh.size) * mesh.size


def run_sharding(mesh: Mesh) -> NamedSharding:
    """Leading (run) axis split over the mesh."""
    return NamedSharding(mesh, P(RUNS))


def replicated(mesh: Mesh) -> NamedSharding:
    """A full copy on every device of the mesh."""
    return NamedSharding(mesh, P())


def describe(mesh: Mesh, runs: int, padded_runs: int) -> str:
    """One log line: devices, processes and how the runs are laid out."""
    d = mesh.devices.flat[0]
    per = padded_runs // mesh.size
    return (
        f"mesh: {mesh.size} {d.platform} device{'s' * (mesh.size > 1)} "
        f"({d.device_kind}) on {jax.process_count()} process"
        f"{'es' * (jax.process_count() > 1)}; {runs} runs, {per} per device"
        f" ({padded_runs - runs} padding)"
    )


def is_writer() -> bool:
    """Only process 0 writes run directories (checkpoints are saved by all)."""
    return jax.process_index() == 0


def barrier(name: str) -> None:
    """Wait until every process reaches this point (no-op on one process)."""
    if jax.process_count() > 1:
        multihost_utils.sync_global_devices(name)


def fetch(tree):
    """Host (NumPy) copy of replicated or sharded arrays, on every process."""
    if jax.process_count() > 1:
        return multihost_utils.process_allgather(tree, tiled=True)
    return jax.device_get(tree)
