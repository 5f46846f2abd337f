"""Every algorithm x representation pair trains end to end, and its representation
loss decreases over a smoke run (the session's ``tiny_training`` runs, which the
fused-loop equivalence and the run-directory tests share)."""

import jax
import numpy as np
import pytest
from tiny_runs import tiny_updates

PAIRS = [
    ("dqn", "amelpred-det"),
    ("dqn", "amelpred-sto"),
    ("td3", "amelpred-det"),
    ("td3", "amelpred-sto"),
    ("td3", "spr"),
    ("td3", "ni"),
    ("sac", "amelpred-det"),
    ("sac", "amelpred-sto"),
    ("sac", "spr"),
    ("sac", "ni"),
]
#: 8 chunks of the TINY shape: 100 random-action steps, then 700 steps that update (the
#: same horizon as the former 4 x 200-step run); chunks 3-8 are more calls of the same
#: compiled block, so the length costs run time only.
CHUNKS = 8


@pytest.mark.slow
@pytest.mark.parametrize("algo,kind", PAIRS)
def test_representation_loss_decreases_over_a_smoke_run(algo, kind, tiny_training):
    run = tiny_training(algo, kind, chunks=CHUNKS)
    updates = tiny_updates(run.trainer.config)
    assert updates == (25 if algo == "dqn" else 100)
    assert [int(log["updates"]) for log in run.logs[:CHUNKS]] == [0] + [updates] * (CHUNKS - 1)
    # chunk 1 is random actions only; from chunk 2 on every iteration updates
    losses = np.stack([log["losses"]["repr_loss"] for log in run.logs[1:CHUNKS]])
    assert losses.shape == (CHUNKS - 1, 2)  # (chunks, seeds)
    assert np.all(np.isfinite(losses)) and np.all(losses[0] > 0)
    assert np.all(losses[-1] < losses[0]), losses
    for leaf in (run.states[CHUNKS].seeds.agent.params, run.logs[CHUNKS - 1]["losses"]):
        assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(leaf))
