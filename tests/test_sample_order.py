"""``TrainConfig.sample_before_add``: the update of iteration t samples the buffer as it
was before iteration t's transitions were stored (so that it need not wait for that env
step), in both loops; off by default, which keeps SB3's store-then-sample order.

From the state after the TINY run's random-action chunk (the shared TD3 run: no update
has happened yet, so the state is the same whatever the sampling order), one and two
iterations are compiled on their own: no whole training block is compiled here."""

import dataclasses

import jax
import numpy as np
import pytest
from tiny_runs import TINY, assert_trees_close, tiny_config

from jaxogn.config import ConfigError, TrainConfig
from jaxogn.training.trainer import make_train

#: The first iteration that updates in a TINY run (learning starts after 100 steps).
FIRST = TINY["learning_starts"]


@pytest.fixture(scope="module")
def first_update(tiny_training):
    """Seed 0 of the shared TD3 run before its first update, and the early-sampling
    trainers of that config (reference and fused loop)."""
    run = tiny_training("td3", "none")
    state = run.states[1]
    assert int(state.iteration) == FIRST and int(state.seeds.buffer.size[0]) == FIRST
    seed = jax.tree.map(lambda x: x[0], state.seeds)
    config = dataclasses.replace(run.trainer.config, sample_before_add=True)
    trainers = {loop: make_train(config, loop=loop) for loop in ("reference", "fused")}
    return run.trainer, trainers, seed


def test_the_paper_order_is_the_default():
    assert TrainConfig().sample_before_add is False
    assert tiny_config().sample_before_add is False


def test_the_update_samples_the_buffer_before_the_iterations_transitions(first_update):
    paper, trainers, seed = first_update
    early = trainers["reference"]
    got, logs = jax.jit(early._reference_iteration)(seed, FIRST)
    assert bool(logs["updated"])
    # the iteration's parts, composed by hand: its env step stores transition FIRST ...
    stepped, _, k_upd, _ = jax.jit(early._env_step, static_argnums=2)(seed, FIRST, False)
    assert int(stepped.buffer.size) == FIRST + 1
    update = jax.jit(early._update, static_argnums=4)
    # ... and the update draws its batch from the FIRST transitions stored before it
    before, _ = update(stepped.agent, seed.buffer, k_upd, FIRST, None)
    after, _ = update(stepped.agent, stepped.buffer, k_upd, FIRST, None)
    assert_trees_close(before, got.agent, 1e-6)
    # the two orders draw different batches from the same key, so the test tells them
    # apart; the paper order's trainer takes the other one
    flat = lambda a: np.concatenate([np.ravel(x) for x in jax.tree.leaves(a.params["critic"])])
    assert not np.allclose(flat(before), flat(after))
    want, _ = jax.jit(paper._reference_iteration)(seed, FIRST)
    assert_trees_close(after, want.agent, 1e-6)


def test_the_fused_loop_samples_in_the_same_order(first_update):
    _, trainers, seed = first_update
    ref, fused = trainers["reference"], trainers["fused"]
    period = fused.schedule.period
    assert period == 2  # TD3's delayed actor step: two iterations per fused body
    got, out = jax.jit(fused._fused_period)(seed, FIRST)
    step = jax.jit(ref._reference_iteration)
    want = seed
    for j in range(period):
        want, logs = step(want, FIRST + j)
        assert bool(logs["updated"]) and bool(out["updated"][j])
    assert_trees_close(want.agent, got.agent, 1e-5)
    assert_trees_close(want.buffer, got.buffer, 0.0)


@pytest.mark.parametrize(
    "fields,reason",
    [
        ({"sample_before_add": 1}, "sample_before_add must be true or false, got 1"),
        (
            {"sample_before_add": True, "learning_starts": 0},
            "sample_before_add needs learning_starts >= num_envs (1), got 0",
        ),
    ],
)
def test_bad_sample_order_is_one_line(fields, reason):
    with pytest.raises(ConfigError) as e:
        tiny_config(**fields)
    assert reason in str(e.value) and "\n" not in str(e.value)
