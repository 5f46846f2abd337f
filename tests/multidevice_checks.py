"""Checks on 4 devices, run by ``test_distributed.test_four_device_checks`` in a
subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` (the flag must
be set before JAX starts, so this file is not collected by the normal run).

Equality across layouts: XLA:CPU vectorises a program differently for a different
number of runs per device (FMA contraction in vector vs scalar loops, the order of
batch reductions), which changes float32 round-off by an ulp; the RL loop amplifies
that to O(1) within a few hundred updates. So per-seed metrics across layouts are
compared after 100 updates with a tolerance (``CLOSE``) ~30x the round-off measured
there and far below the difference between two seeds (each test also checks that the
comparison tells seeds apart); what does not depend on float arithmetic (PRNG keys,
counters, hyperparameters) and resuming on the same layout must be bit-identical.
"""

import re
import shutil

import jax
import numpy as np
import pytest
from jax.sharding import PartitionSpec as P
from tiny_runs import CLOSE, TINY, deterministic, lines, per_seed

from jaxogn.config import make_config
from jaxogn.experiment import runner
from jaxogn.training import distributed
from jaxogn.training.trainer import make_train

assert jax.device_count() == 4, "run with XLA_FLAGS=--xla_force_host_platform_device_count=4"


def assert_same_structure(a, b):
    assert [sorted(r) for r in a] == [sorted(r) for r in b]
    assert [(r["kind"], r["chunk"]) for r in a] == [(r["kind"], r["chunk"]) for r in b]


# ---- 6 seeds on 4 devices: layout, padding, outputs, checkpoints, resume ------------------
# One pair of runs serves every check (each layout is a program to compile, 30-60 s on a
# 2-core CPU): 6 seeds padded to 8 runs shard 2 runs a device as 8 seeds would, and the
# sharded sweep below (3 points x 2 seeds, padded to 8) is the same program again.
@pytest.fixture(scope="module")
def six(tmp_path_factory):
    """6 seeds through runner.run on 1 and on 4 devices, checkpointing every chunk."""
    cfg = make_config("td3", "none", "smoke", **{**TINY, "num_seeds": 6})
    root = tmp_path_factory.mktemp("six")
    runs = {
        d: runner.run(cfg, root / f"d{d}", devices=d, progress=False, checkpoint_every=1)
        for d in (1, 4)
    }
    return cfg, root, runs


def test_runs_live_on_four_devices(six):
    _, _, runs = six
    state, _ = runs[4]
    for leaf in jax.tree.leaves(state.seeds):
        assert leaf.sharding.spec == P("runs") and leaf.sharding.device_set == set(jax.devices())
        starts = sorted(s.index[0].start for s in leaf.addressable_shards)
        assert starts == [0, 2, 4, 6] and all(s.data.shape[0] == 2 for s in leaf.addressable_shards)
    assert state.iteration.sharding.is_fully_replicated
    assert len(state.iteration.sharding.device_set) == 4


def test_block_gathers_only_the_small_logs(six):
    """Inside a compiled block (what runner.run runs) the state never moves between
    devices: the only collectives are all-gathers of per-run scalars (the logs), at most
    8 (padded runs) elements."""
    cfg, _, runs = six
    trainer = make_train(cfg, mesh=distributed.make_mesh(4))
    assert trainer.layout.padded_runs == 8
    hlo = trainer.block.lower(runs[4][0]).compile().as_text()
    ops = re.findall(
        r"= (\w+)\[([\d,]*)\][^=]*? (all-gather|all-reduce|all-to-all|"
        r"collective-permute|reduce-scatter)\(",
        hlo,
    )
    assert ops, "expected the log all-gathers"
    assert {op for _, _, op in ops} == {"all-gather"}
    assert all(int(np.prod([int(d) for d in dims.split(",") if d])) <= 8 for _, dims, _ in ops)


def test_padding_never_reaches_the_outputs(six):
    cfg, root, runs = six
    state, _ = runs[4]
    assert state.seeds.key.shape[0] == 8  # the state holds the padding
    compile_line = lines(root / "d4")[0]
    assert compile_line["runs"] == 6 and compile_line["padded_runs"] == 8
    assert compile_line["devices"] == 4
    records = lines(root / "d4")[1:]
    assert per_seed(records).shape[0] == 6
    npz = np.load(root / "d4" / "eval" / "step_0000200.npz")
    assert all(npz[k].shape[0] == 6 for k in ("return", "success", "positions", "cause"))
    keys = np.asarray(
        make_train(cfg, mesh=distributed.make_mesh(4)).layout.run_keys(jax.random.PRNGKey(cfg.seed))
    )
    np.testing.assert_array_equal(keys[:6], jax.random.split(jax.random.PRNGKey(cfg.seed), 6))
    assert not {tuple(k) for k in keys[6:]} & {tuple(k) for k in keys[:6]}


def test_padded_run_matches_unsharded(six):
    _, root, runs = six
    (s1, _), (s4, _) = runs[1], runs[4]
    # arithmetic-free parts of the state are identical run by run
    for get in (
        lambda s: s.seeds.key,
        lambda s: s.seeds.buffer.size,
        lambda s: s.seeds.agent.hparams,
    ):
        for a, b in zip(jax.tree.leaves(get(s1)), jax.tree.leaves(get(s4)), strict=True):
            np.testing.assert_array_equal(np.asarray(b)[:6], a)
    np.testing.assert_array_equal(s4.iteration, s1.iteration)
    one, four = deterministic(lines(root / "d1")), deterministic(lines(root / "d4"))
    assert_same_structure(one, four)
    for a, b in zip(one, four, strict=True):
        assert a.get("episodes") == b.get("episodes")
    np.testing.assert_allclose(per_seed(four), per_seed(one), **CLOSE)
    assert not np.allclose(per_seed(four)[::-1], per_seed(one), **CLOSE)
    for k in ("return", "success", "final_distance"):
        np.testing.assert_allclose(
            np.load(root / "d4" / "eval" / "step_0000200.npz")[k],
            np.load(root / "d1" / "eval" / "step_0000200.npz")[k],
            **CLOSE,
        )


def test_sharded_resume_is_bit_identical_and_moves_between_device_counts(six, tmp_path):
    cfg, root, _ = six
    runner.run(cfg, tmp_path / "r", devices=4, progress=False, checkpoint_every=1, stop_after=1)
    shutil.copytree(tmp_path / "r", tmp_path / "r1")
    state, resumed = runner.run(
        cfg, tmp_path / "r", devices=4, progress=False, checkpoint_every=1, resume=True
    )
    assert [r["chunk"] for r in resumed if r["kind"] == "chunk"] == [2]
    assert state.seeds.obs.sharding.spec == P("runs")
    assert deterministic(lines(tmp_path / "r")) == deterministic(lines(root / "d4"))
    # a checkpoint of 8 padded runs on 4 devices continues on 1 device (6 runs)
    runner.run(cfg, tmp_path / "r1", devices=1, progress=False, checkpoint_every=1, resume=True)
    moved, one = deterministic(lines(tmp_path / "r1")), deterministic(lines(root / "d1"))
    assert_same_structure(moved, one)
    np.testing.assert_allclose(per_seed(moved), per_seed(one), **CLOSE)


# ---- a sweep sharded over 4 devices: layout and resume ---------------------------------
SWEEP = {"lr": [1e-4, 1e-3, 3e-3]}


def test_sharded_sweep_resumes_bit_identically(tmp_path):
    cfg = make_config("td3", "none", "smoke", **TINY)
    state, _ = runner.run(cfg, tmp_path / "s", devices=4, progress=False, sweep=SWEEP)
    np.testing.assert_array_equal(
        state.seeds.agent.hparams["lr"],
        np.float32([1e-4, 1e-4, 1e-3, 1e-3, 3e-3, 3e-3, 1e-4, 1e-4]),  # 2 padding runs
    )
    runner.run(cfg, tmp_path / "r", devices=4, progress=False, sweep=SWEEP, stop_after=1)
    _, resumed = runner.run(
        cfg, tmp_path / "r", devices=4, progress=False, sweep=SWEEP, resume=True
    )
    assert {r["sweep"] for r in resumed} == {"lr=0.0001", "lr=0.001", "lr=0.003"}
    for point in ("lr=0.0001", "lr=0.001", "lr=0.003"):
        straight = deterministic(lines(tmp_path / "s" / point))
        assert deterministic(lines(tmp_path / "r" / point)) == straight
        assert per_seed(straight).shape[0] == 2
    assert (tmp_path / "r" / "sweep.md").read_text() == (tmp_path / "s" / "sweep.md").read_text()
