"""benchmarks/train_profile.py's method grid and update schedule (what its kernel
counts are per), and its count on a small while-loop program. No compilation of an
agent: the trainers are only built."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from benchmarks.train_profile import count_kernels, methods, trip_iterations, update_dues
from jaxogn.config import make_config
from jaxogn.methods import ALGOS, CONTINUOUS_ONLY_REPRS, REPRS
from jaxogn.training.trainer import make_train


def test_all_methods_are_every_algorithm_with_every_representation_it_takes():
    grid = methods("all")
    assert len(grid) == len(set(grid))
    assert {m.split(":")[0] for m in grid} == set(ALGOS)
    assert {m.split(":")[1] for m in grid} == set(REPRS)
    assert not [m for m in grid if m.startswith("dqn:") and m[4:] in CONTINUOUS_ONLY_REPRS]
    assert methods("td3:none,sac:spr") == ["td3:none", "sac:spr"]


def test_the_update_part_runs_one_fused_body_of_updates():
    def trainer(algo):
        return make_train(make_config(algo, "none", "paper", num_seeds=1), loop="fused")

    td3, sac, dqn = trainer("td3"), trainer("sac"), trainer("dqn")
    # TD3: policy delay 2, so an update without and one with the actor step, 2 iterations
    assert update_dues(td3) == (False, True) and trip_iterations(td3, "update", "") == 2
    assert update_dues(sac) == (True,) and trip_iterations(sac, "update", "") == 1
    # DQN: one update per 4 env iterations
    assert update_dues(dqn) == (False,) and trip_iterations(dqn, "update", "") == 4
    assert trip_iterations(td3, "chunk", "ref") == 1 and trip_iterations(td3, "chunk", "fused") == 2


def test_count_kernels_counts_the_loop_body():
    def loop(x):
        return jax.lax.fori_loop(0, 3, lambda i, y: jnp.tanh(y @ y) + i, x)

    hlo = jax.jit(loop).lower(jnp.ones((8, 8))).compile().as_text()
    counts = count_kernels(hlo)
    assert sum(counts.values()) >= 1 and set(counts) <= {"fusion", "dot", "custom-call", "copy"}
