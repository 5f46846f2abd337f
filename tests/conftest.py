"""Shared test setup: cheaper XLA:CPU compiles, a persistent JAX compilation cache,
env-state builders, and the session's tiny trainers.

Fixtures other tests can use (session-scoped; names are stable):

- ``build``: builders of constructed env states (``build.sim``, ``build.state``,
  ``build.stack``).
- ``tiny_trainer(algo, rep, loop="reference")``: the trainer of
  ``tiny_runs.tiny_config(algo, rep)`` (the ``TINY`` shape), built once per session;
  its jitted ``block``/``evaluate`` compile on first use, once per session.
- ``tiny_training(algo, rep, chunks=TINY_CHUNKS, loop="reference")``: that trainer run
  from its default seed with ``tiny_runs.train_chunks`` for at least ``chunks`` chunks
  (the run is extended on demand and shared): ``.trainer``, ``.logs`` (host logs per
  chunk), ``.states`` (host copies of the state before chunk 1, after chunk 1, ...)
  and ``.evaluate(chunk)`` (the trainer's evaluation of ``states[chunk]``, cached).
  Treat all of it as read-only.
- ``tiny_run_dir(algo, rep)``: a finished run directory of ``runner.run(tiny_config(algo,
  rep), checkpoint_every=1)`` (2 chunks, both checkpointed, one evaluation at step 200),
  made once per session: ``(path, records)``. Read-only: copy it before changing it.

The reference loop is what ``runner.run`` uses on the CPU, so a run directory of the
same config (``runner.run(tiny_config(...))``) reuses these programs from the cache.
"""

from __future__ import annotations

import os

# Most of CI's time is XLA:CPU compiling small programs. LLVM's expensive passes cost
# ~15 % of a compile-bound test (fused loop, td3-none: 49 -> 41 s) and nothing at run
# time (10 000 steps x 1 024 envs: 144 -> 135 s); float semantics are unchanged (no
# fast math). Set before JAX starts; the subprocesses tests start inherit it.
os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_llvm_disable_expensive_passes=true"
).strip()

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import TINY_CHUNKS, tiny_config, train_chunks

from jaxogn.env import EnvParams, EnvState, SimState
from jaxogn.experiment import runner
from jaxogn.pid import pid_reset
from jaxogn.sim.dynamics import RigidBody, euler_to_quat
from jaxogn.training.trainer import make_train

#: The modules that take longest on one worker (compiling programs of their own), longest
#: first: per-module sums of ``--durations=0`` on the 2-core CPU, 2026-12-21 (BENCHMARKS.md).
#: With ``-n 2``, pyproject's addopts hand whole modules to the workers (``--dist
#: loadscope``: a module's fixtures are built on one worker, not on both) in collection
#: order (``--no-loadscope-reorder``), so these start first and the run does not end
#: waiting for one long module that started last; the others follow in file order.
SLOW_MODULES = (
    "test_fused_loop.py",
    "test_train.py",
    "test_other_envs.py",
    "test_protocol.py",
    "test_variants.py",
    "test_benchmarks.py",
    "test_agents.py",
    "test_distributed.py",
    "test_representation_training.py",
    "test_variants_cli.py",
    "test_grid.py",
    "test_env.py",
    "test_readme.py",
    "test_sweep.py",
    "test_export.py",
    "test_amelpred.py",
    "test_cli.py",
    "test_toy_representation.py",
)


def pytest_collection_modifyitems(config, items):
    """``SLOW_MODULES`` first, each module's tests kept together and in their order."""
    rank = {name: i for i, name in enumerate(SLOW_MODULES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))


def pytest_configure(config):
    """Keep compiled XLA programs under the pytest cache so that reruns skip compiling;
    the environment variables hand the same cache to the subprocesses tests start (the
    CLI, README blocks), so that one cold run compiles a shared program once. Without
    pytest's cache plugin (``-p no:cacheprovider``) nothing is cached."""
    if getattr(config, "cache", None) is None:
        return
    cache_dir = config.cache.mkdir("jax_compilation_cache")
    jax.config.update("jax_compilation_cache_dir", str(cache_dir))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(cache_dir))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")


def sim_at(params: EnvParams, pos, yaw=0.0, roll=0.0, vel=(0.0, 0.0, 0.0)) -> SimState:
    """A vehicle at ``pos`` (3,) m with heading ``yaw`` and roll ``roll`` (rad), world
    velocity ``vel`` (m/s), no rotation, motors at hover thrust and the PID reset there."""
    body = RigidBody(
        pos=jnp.asarray(pos, jnp.float32),
        quat=euler_to_quat(jnp.float32(roll), jnp.float32(0.0), jnp.float32(yaw)),
        vel=jnp.asarray(vel, jnp.float32),
        omega=jnp.zeros(3, jnp.float32),
    )
    hover = params.vehicle.mass * params.vehicle.gravity / 4.0
    return SimState(
        body=body, motor=jnp.full(4, hover, jnp.float32), pid=pid_reset(params.pid, body)
    )


def state_at(
    params: EnvParams,
    pos,
    target,
    yaw=0.0,
    roll=0.0,
    vel=(0.0, 0.0, 0.0),
    time=0.0,
    outside_count=0,
    risk_count=0,
    still_time=0.0,
) -> EnvState:
    """A constructed episode state: ``sim_at(...)`` flying toward ``target`` (3,) m with
    the given clock (s) and termination counters."""
    return EnvState(
        sim=sim_at(params, pos, yaw, roll, vel),
        target=jnp.asarray(target, jnp.float32),
        target_index=jnp.zeros((), jnp.int32),
        time=jnp.float32(time),
        steps=jnp.zeros((), jnp.int32),
        outside_count=jnp.int32(outside_count),
        risk_count=jnp.int32(risk_count),
        still_time=jnp.float32(still_time),
    )


def stack(trees):
    """Stack a list of equally shaped pytrees into one batched pytree."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)


@pytest.fixture(scope="session")
def build():
    """Builders of constructed states: ``build.sim``, ``build.state``, ``build.stack``."""
    return SimpleNamespace(sim=sim_at, state=state_at, stack=stack)


@pytest.fixture(scope="session")
def tiny_trainer():
    """``get(algo, rep, loop="reference")``: the session's trainer of ``tiny_config``."""
    trainers = {}

    def get(algo, rep, loop="reference"):
        if (algo, rep, loop) not in trainers:
            trainers[algo, rep, loop] = make_train(tiny_config(algo, rep), loop=loop)
        return trainers[algo, rep, loop]

    return get


class TinyTraining:
    """One tiny run of a trainer, extended on demand (see ``tiny_training``)."""

    def __init__(self, trainer):
        self.trainer = trainer
        self._state = trainer.init()  # device arrays, as the block's outputs are
        self.states = [jax.device_get(self._state)]
        self.logs = []
        self._evaluations = {}

    def extend(self, chunks):
        while len(self.logs) < chunks:
            self._state, logs = train_chunks(self.trainer, self._state, 1)
            self.logs += logs
            self.states.append(jax.device_get(self._state))
        return self

    def evaluate(self, chunk):
        """The evaluation results (host arrays) of ``states[chunk]``."""
        if chunk not in self._evaluations:
            results = self.trainer.evaluate(self.states[chunk])
            self._evaluations[chunk] = jax.tree.map(np.asarray, jax.device_get(results))
        return self._evaluations[chunk]


@pytest.fixture(scope="session")
def tiny_training(tiny_trainer):
    """``get(algo, rep, chunks=TINY_CHUNKS, loop="reference")``: the session's tiny run
    of that trainer, trained for at least ``chunks`` chunks (see the module docstring)."""
    runs = {}

    def get(algo, rep, chunks=TINY_CHUNKS, loop="reference"):
        if (algo, rep, loop) not in runs:
            runs[algo, rep, loop] = TinyTraining(tiny_trainer(algo, rep, loop))
        return runs[algo, rep, loop].extend(chunks)

    return get


@pytest.fixture(scope="session")
def tiny_run_dir(tmp_path_factory):
    """``get(algo, rep)``: the session's finished run directory of ``tiny_config``."""
    runs = {}

    def get(algo, rep):
        if (algo, rep) not in runs:
            out = tmp_path_factory.mktemp(f"tiny-{algo}-{rep}") / "run"
            _, records = runner.run(tiny_config(algo, rep), out, progress=False, checkpoint_every=1)
            runs[algo, rep] = (out, records)
        return runs[algo, rep]

    return get
