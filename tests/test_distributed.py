"""Devices and hosts: launch detection, meshes and padding, the process-0 write gate,
and (in a subprocess with 4 CPU devices) the sharded checks of multidevice_checks.py."""

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import jax
import pytest
from tiny_runs import TINY

from jaxogn.config import ConfigError, make_config
from jaxogn.experiment import runner
from jaxogn.experiment.rundir import Checkpoints, RunDir, SweepDir
from jaxogn.training import distributed


# ---- launching: which environment means several processes ------------------------------
def test_distributed_args_from_the_environment():
    explicit = {
        "JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234",
        "JAX_NUM_PROCESSES": "2",
        "JAX_PROCESS_ID": "1",
    }
    assert distributed.distributed_args(explicit) == {
        "coordinator_address": "10.0.0.1:1234",
        "num_processes": 2,
        "process_id": 1,
    }
    assert distributed.distributed_args({}) is None
    # a batch script of a 4-task allocation runs one process: not a multi-process job
    assert distributed.distributed_args({"SLURM_NTASKS": "4", "SLURM_PROCID": "0"}) is None
    assert distributed.distributed_args({"SLURM_STEP_NUM_TASKS": "1"}) is None
    assert distributed.distributed_args({"SLURM_STEP_NUM_TASKS": "4"}) == {}  # srun: detect
    assert distributed.distributed_args({"OMPI_COMM_WORLD_SIZE": "8"}) == {}  # mpirun


@pytest.mark.parametrize(
    "env,reason",
    [
        ({"JAX_COORDINATOR_ADDRESS": "h:1"}, "JAX_NUM_PROCESSES and JAX_PROCESS_ID is not"),
        (
            {"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"},
            "must be integers, got 'two' and '0'",
        ),
        (
            {"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"},
            "need 0 <= JAX_PROCESS_ID < JAX_NUM_PROCESSES, got 2 and 2",
        ),
    ],
)
def test_bad_launch_environment_is_one_line(env, reason):
    with pytest.raises(ConfigError) as e:
        distributed.distributed_args(env)
    assert reason in str(e.value) and "\n" not in str(e.value)


def test_initialize_distributed_joins_only_when_asked(monkeypatch):
    calls = []
    monkeypatch.setattr(jax.distributed, "is_initialized", lambda: False)
    monkeypatch.setattr(jax.distributed, "initialize", lambda **kw: calls.append(kw))
    assert distributed.initialize_distributed({}) is False
    assert distributed.initialize_distributed({"SLURM_NTASKS": "4"}) is False
    assert calls == []
    env = {"JAX_COORDINATOR_ADDRESS": "h:1", "JAX_NUM_PROCESSES": "3", "JAX_PROCESS_ID": "0"}
    assert distributed.initialize_distributed(env) is True
    assert distributed.initialize_distributed({"OMPI_COMM_WORLD_SIZE": "2"}) is True
    assert calls == [{"coordinator_address": "h:1", "num_processes": 3, "process_id": 0}, {}]


# ---- meshes and padding ----------------------------------------------------------------
def test_mesh_and_padding():
    mesh = distributed.make_mesh()
    assert mesh.axis_names == ("runs",) and mesh.size == jax.device_count()
    for bad, reason in ((0, "positive integer"), (True, "positive integer"), (99, "only")):
        with pytest.raises(ConfigError, match=reason):
            distributed.make_mesh(bad)
    # runs rounded up to a multiple of the device count (hand values)
    cases = {(8, 4): 8, (6, 4): 8, (1, 4): 4, (9, 8): 16, (5, 1): 5, (3, 3): 3}
    for (runs, devices), want in cases.items():
        assert distributed.padded(runs, SimpleNamespace(size=devices)) == want
    line = distributed.describe(mesh, 2, 2)
    assert line.startswith(f"mesh: {mesh.size} cpu device") and "2 runs" in line


# ---- only process 0 writes ---------------------------------------------------------------
@pytest.mark.slow
def test_only_process_zero_writes(monkeypatch, tmp_path, capsys):
    """As process 1 of a job: no directory, file or line is written (run and sweep
    directories), while the (collective) checkpoint saves still happen."""
    monkeypatch.setattr(jax, "process_index", lambda *a, **k: 1)
    assert not distributed.is_writer()
    saved = []
    monkeypatch.setattr(Checkpoints, "save", lambda self, chunk, state: saved.append(chunk))
    cfg = make_config("td3", "none", "smoke", **TINY)
    _, records = runner.run(cfg, tmp_path / "run", progress=False, checkpoint_every=1)
    assert not (tmp_path / "run").exists()
    assert [r["kind"] for r in records] == ["compile", "chunk", "chunk", "eval"]
    assert saved == [1, 2]
    assert capsys.readouterr().out == ""
    RunDir(tmp_path / "d", cfg, writer=distributed.is_writer()).log({"kind": "chunk"})
    SweepDir(tmp_path / "s", cfg, {"lr": [1e-3]}, (("lr=0.001", cfg),), writer=False)
    assert not (tmp_path / "d").exists() and not (tmp_path / "s").exists()


# ---- 4 devices -------------------------------------------------------------------------------
@pytest.mark.slow
def test_four_device_checks():
    """multidevice_checks.py under ``--xla_force_host_platform_device_count=4`` (JAX
    reads the flag once, at start-up, so it needs its own process)."""
    flags = os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    env = {**os.environ, "XLA_FLAGS": flags.strip(), "JAX_PLATFORMS": "cpu"}
    checks = Path(__file__).with_name("multidevice_checks.py")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", str(checks)],
        env=env,
        capture_output=True,
        text=True,
        timeout=1500,
        cwd=checks.parent.parent,
    )
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-3000:]
