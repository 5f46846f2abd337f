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


# ---- 8 seeds: sharded over 4 devices == one device -------------------------------------
@pytest.fixture(scope="module")
def eight():
    """8 seeds through the Trainer API on 1 and on 4 devices: (trainer, state, logs)."""
    cfg = make_config("td3", "none", "smoke", **{**TINY, "num_seeds": 8})
    out = {}
    for d in (1, 4):
        trainer = make_train(cfg, mesh=distributed.make_mesh(d))
        state, logs = trainer.init(), []
        for _ in range(cfg.num_chunks):
            state, log = trainer.chunk(state)
            logs.append(jax.device_get(log))
        out[d] = (trainer, state, logs)
    return out


def test_eight_seeds_live_on_four_devices(eight):
    trainer, state, logs = eight[4]
    assert trainer.padded_runs == 8
    for leaf in jax.tree.leaves(state.seeds):
        assert leaf.sharding.spec == P("runs") and leaf.sharding.device_set == set(jax.devices())
        starts = sorted(s.index[0].start for s in leaf.addressable_shards)
        assert starts == [0, 2, 4, 6] and all(s.data.shape[0] == 2 for s in leaf.addressable_shards)
    assert state.iteration.sharding.is_fully_replicated
    assert len(state.iteration.sharding.device_set) == 4
    assert logs[-1]["episode_return"].shape == (8,)


def test_chunk_gathers_only_the_small_logs(eight):
    """Inside a compiled chunk the state never moves between devices: the only
    collectives are all-gathers of per-run scalars (the logs), at most 8 elements."""
    trainer, state, _ = eight[4]
    hlo = trainer.chunk.lower(state).compile().as_text()
    ops = re.findall(
        r"= (\w+)\[([\d,]*)\][^=]*? (all-gather|all-reduce|all-to-all|"
        r"collective-permute|reduce-scatter)\(",
        hlo,
    )
    assert ops, "expected the log all-gathers"
    assert {op for _, _, op in ops} == {"all-gather"}
    assert all(int(np.prod([int(d) for d in dims.split(",") if d])) <= 8 for _, dims, _ in ops)


def test_eight_seeds_match_unsharded(eight):
    (_, s1, l1), (_, s4, l4) = eight[1], eight[4]
    assert jax.tree.structure(l1) == jax.tree.structure(l4)
    # arithmetic-free parts of the state are identical run by run
    for get in (
        lambda s: s.seeds.key,
        lambda s: s.seeds.buffer.size,
        lambda s: s.seeds.agent.hparams,
        lambda s: s.iteration,
    ):
        for a, b in zip(jax.tree.leaves(get(s1)), jax.tree.leaves(get(s4)), strict=True):
            np.testing.assert_array_equal(a, b)
    for a, b in zip(l1, l4, strict=True):
        assert int(a["updates"]) == int(b["updates"])
        np.testing.assert_array_equal(a["episodes"], b["episodes"])
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
            np.testing.assert_allclose(x, y, **CLOSE)
    # the tolerance tells seeds apart: the sharded seeds in another order do not match
    swapped = np.roll(l4[-1]["losses"]["critic_loss"], 1)
    assert not np.allclose(swapped, l1[-1]["losses"]["critic_loss"], **CLOSE)


# ---- 6 seeds on 4 devices: padding, outputs, checkpoints, resume -------------------------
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
        make_train(cfg, mesh=distributed.make_mesh(4)).run_keys(jax.random.PRNGKey(cfg.seed))
    )
    np.testing.assert_array_equal(keys[:6], jax.random.split(jax.random.PRNGKey(cfg.seed), 6))
    assert not {tuple(k) for k in keys[6:]} & {tuple(k) for k in keys[:6]}


def test_padded_run_matches_unsharded(six):
    _, root, _ = six
    one, four = deterministic(lines(root / "d1")), deterministic(lines(root / "d4"))
    assert_same_structure(one, four)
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
