"""Resuming keeps every result: a run interrupted inside a chunk (after a time-based
partial checkpoint) resumes to the same state and records as an uninterrupted one,
and checkpoints hold zero-size arrays (as a Brax env state has)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import TINY, assert_trees_close, deterministic, lines

from jaxogn.config import make_config
from jaxogn.experiment import runner
from jaxogn.experiment.interrupt import Interrupted
from jaxogn.experiment.rundir import Checkpoints

CONFIG = make_config("td3", "none", "smoke", **TINY)  # 2 chunks of 2 blocks each


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "run"
    state, _ = runner.run(CONFIG, out, progress=False)
    return state, out


def test_resume_inside_a_chunk_gives_the_uninterrupted_run(uninterrupted, tmp_path, monkeypatch):
    want_state, want_dir = uninterrupted
    saves = []
    save = runner.MidChunk.save

    def save_then_interrupt(self, *args):
        save(self, *args)
        saves.append(self.chunk)
        if len(saves) == 2:  # inside chunk 2, after its evaluation-free first block
            raise Interrupted()

    monkeypatch.setattr(runner.MidChunk, "save", save_then_interrupt)
    out = tmp_path / "run"
    with pytest.raises(Interrupted) as stopped:
        runner.run(CONFIG, out, progress=False, checkpoint_minutes=0)
    assert saves == [1, 2]
    assert (stopped.value.saved, stopped.value.chunk, stopped.value.partial) == (1, 2, 50)
    assert [r["chunk"] for r in lines(out) if r["kind"] == "chunk"] == [1]
    monkeypatch.setattr(runner.MidChunk, "save", save)

    got_state, records = runner.run(CONFIG, out, progress=False, resume=True)
    assert [r["chunk"] for r in records if r["kind"] == "chunk"] == [2]
    assert deterministic(lines(out)) == deterministic(lines(want_dir))
    assert_trees_close(want_state, got_state, 0.0)
    assert not (out / "checkpoints-partial").exists()  # superseded once the run is done
    files = sorted(p.name for p in (out / "eval").iterdir())
    assert files == sorted(p.name for p in (want_dir / "eval").iterdir())


def test_zero_size_arrays_are_checkpointed(tmp_path):
    tree = {"x": jnp.arange(3.0), "empty": jnp.zeros((2, 0)), "nested": {"e": jnp.zeros(0)}}
    checkpoints = Checkpoints(tmp_path / "checkpoints")
    checkpoints.save(1, tree)
    checkpoints.close()
    abstract = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=x.sharding), tree
    )
    back = Checkpoints(tmp_path / "checkpoints").restore(1, abstract)
    assert jax.tree.structure(back) == jax.tree.structure(tree)
    for a, b in zip(jax.tree.leaves(tree), jax.tree.leaves(back), strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
