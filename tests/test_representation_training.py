"""Every algorithm x representation pair trains end to end, and its representation
loss decreases over a smoke run."""

import numpy as np
import pytest

from jaxogn.config import make_config
from jaxogn.training.trainer import make_train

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


@pytest.mark.slow
@pytest.mark.parametrize("algo,kind", PAIRS)
def test_representation_loss_decreases_over_a_smoke_run(algo, kind):
    cfg = make_config(
        algo,
        kind,
        "smoke",
        num_seeds=2,
        total_steps=800,
        chunk_steps=200,
        learning_starts=100,
        buffer_capacity=1024,
        eval_chunks=(4,),
        eval_trials=1,
        agent={"hidden": (16, 16)},
        representation={"hidden_dim": 32, "latent_dim": 8, "model_hidden_dim": 32},
    )
    trainer = make_train(cfg)
    state = trainer.init()
    losses = []
    for _ in range(cfg.num_chunks):
        state, logs = trainer.chunk(state)
        losses.append(np.asarray(logs["losses"]["repr_loss"]))
    losses = np.stack(losses)  # (chunks, seeds)
    assert np.all(np.isfinite(losses)) and np.all(losses[0] > 0)
    assert np.all(losses[-1] < losses[0]), losses
