"""The fused train loop (no conditional inside an iteration) against the reference
loop (``lax.cond`` gates): the same metrics and parameters from the same seed, for
pairs that cover every algorithm and every representation; and the static schedule of
its scan body."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from tiny_runs import assert_trees_close

from jaxogn.config import make_config
from jaxogn.methods import ALGOS, CONTINUOUS_ONLY_REPRS, REPRS
from jaxogn.training.trainer import Schedule, make_train, schedule

#: Every algorithm bare and with a representation, every representation at least once,
#: AmelPredSto under the hard (DQN) and the soft (TD3) target update. Each pair compiles
#: both loops (60-140 s on a 2-core CI machine); that every one of the 13 pairs trains is
#: test_representation_training's job.
PAIRS = [
    ("dqn", "none"),
    ("dqn", "amelpred-sto"),
    ("td3", "none"),
    ("td3", "amelpred-sto"),
    ("td3", "spr"),
    ("sac", "none"),
    ("sac", "amelpred-det"),
    ("sac", "ni"),
]


def test_pairs_cover_every_algorithm_and_representation():
    assert {a for a, _ in PAIRS} == set(ALGOS) and {r for _, r in PAIRS} == set(REPRS)
    assert not {r for a, r in PAIRS if a == "dqn"} & set(CONTINUOUS_ONLY_REPRS)


def _config(algo, rep, **run):
    small = dict(total_steps=144, chunk_steps=144, learning_starts=96, eval_chunks=(1,))
    return make_config(algo, rep, "smoke", **{**small, **run})


def test_schedule_of_the_paper_presets():
    td3 = make_config("td3", "amelpred-sto", "paper")
    assert schedule(td3, 2) == Schedule(2, (True, True), ((False,), (True,)))
    dqn = make_config("dqn", "none", "paper")
    assert schedule(dqn, None) == Schedule(
        4, (True, False, False, False), ((False,), (False,), (False,), (False,))
    )
    # fast preset: 2 gradient steps per iteration, so every iteration's second step
    # carries TD3's delayed actor step
    fast = make_config("td3", "none", "fast")
    assert schedule(fast, 2) == Schedule(1, (True,), ((False, True),))
    # SAC updates its actor every step
    sac = make_config("sac", "none", "paper")
    assert schedule(sac, 1) == Schedule(1, (True,), ((True,),))


def test_schedule_falls_back_to_traced_gates_when_unaligned():
    odd_start = make_config("td3", "none", "paper", learning_starts=2049)
    assert schedule(odd_start, 2) == Schedule(1, (True,), ((None,),))
    odd_chunk = make_config(
        "dqn", "none", "smoke", chunk_steps=250, total_steps=500, eval_chunks=(2,)
    )
    assert schedule(odd_chunk, None) == Schedule(1, (None,), ((None,),))


#: Pairs whose trained policies also fly the evaluation (one per algorithm: the
#: evaluation program is the same for both loops, so it only checks that the trained
#: parameters' small differences stay small in closed loop; compiling it costs CI time).
EVALUATED = {("td3", "amelpred-sto"), ("sac", "none"), ("dqn", "amelpred-sto")}


def _run(config, loop, evaluate=True):
    trainer = make_train(config, loop=loop)
    state = trainer.init()
    state, logs = trainer.chunk(state)
    episodes = {}
    if evaluate:
        results = trainer.evaluate(state)
        episodes = {k: np.mean(results[k]) for k in ("return", "final_distance", "success")}
    return jax.device_get((logs, state.seeds.agent)), jax.device_get(episodes)


@pytest.mark.slow
@pytest.mark.parametrize("algo,rep", PAIRS, ids=[f"{a}-{r}" for a, r in PAIRS])
def test_fused_loop_equals_the_reference_loop(algo, rep):
    config = _config(algo, rep)
    evaluate = (algo, rep) in EVALUATED
    (ref_train, ref_eval), (fused_train, fused_eval) = (
        _run(config, "reference", evaluate),
        _run(config, "fused", evaluate),
    )
    # Same arithmetic except where XLA vectorises a reduction differently in the two
    # programs: after 48 updates logs, parameters and optimiser states agree to float32
    # round-off (measured <= 1.2e-5 of each leaf's scale; many pairs bit-identical);
    # over hundreds of updates it grows as any RL run's does (ReLU units switching), so
    # the horizon is short. A 60 s closed-loop evaluation flight can amplify it to
    # centimetres in a single episode, so evaluation compares the means over episodes.
    assert_trees_close(ref_train, fused_train, 1e-4)
    for key, value in ref_eval.items():
        assert abs(fused_eval[key] - value) <= 0.01 * max(1.0, abs(value)), key


def test_fused_loop_with_an_unaligned_schedule_matches():
    config = _config("td3", "none", learning_starts=97)
    assert make_train(config, loop="fused").schedule.period == 1
    (ref_train, _), (fused_train, _) = (
        _run(config, "reference", False),
        _run(config, "fused", False),
    )
    assert_trees_close(ref_train, fused_train, 1e-4)


def test_block_iterations_must_divide_the_chunk():
    with pytest.raises(ValueError, match="divide a chunk"):
        make_train(_config("td3", "none"), loop="fused", block_iterations=7)
    with pytest.raises(ValueError, match="unknown loop"):
        make_train(_config("td3", "none"), loop="fast")
