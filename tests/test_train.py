"""The compiled train loop: seeds, reproducibility, trace count, resume, evaluation
metrics, learning on a simple variant of the task, and the command line."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny_runs import TINY, TINY_CHUNKS, deterministic, lines, tiny_config, train_chunks

from jaxogn.cli import main as cli
from jaxogn.config import make_config
from jaxogn.env import CAUSE
from jaxogn.experiment import runner
from jaxogn.training.evaluate import run_episodes, summarise
from jaxogn.training.metrics import (
    distance_to_success,
    path_length,
    shortest_path,
    spl,
    success_rate,
)
from jaxogn.training.trainer import TRACE_COUNTS, make_train, updates_before


# ---- metrics on constructed trajectories ---------------------------------------------
def test_metrics_hand_computed():
    start = jnp.zeros(3)
    positions = jnp.array([[[3.0, 0, 0], [3.0, 4.0, 0], [9.0, 9.0, 9.0]]])
    valid = jnp.array([[True, True, False]])
    np.testing.assert_allclose(path_length(start[None], positions, valid), [7.0])
    target = jnp.array([[2.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(shortest_path(start, target, 0.5), [1.5, 0.5])
    success = jnp.array([True, True, False, True])
    shortest = jnp.array([1.5, 2.0, 1.0, 3.0])
    flown = jnp.array([3.0, 1.0, 1.0, 3.0])
    # 1.5/3 + 2/2 (flown < shortest) + 0 (failed) + 3/3
    np.testing.assert_allclose(spl(success, shortest, flown), (0.5 + 1.0 + 0.0 + 1.0) / 4)
    np.testing.assert_allclose(success_rate(success), 0.75)
    # Ring [D_risk, D_g] = [0.22, 0.345]: a crash 0.05 m into the risk disk (d = 0.17)
    # is 0.05 m from success, an ending in the ring 0, outside the ring d - D_g.
    ends = jnp.array([0.17, 0.3, 0.5, 1.345])
    np.testing.assert_allclose(
        distance_to_success(ends, 0.345, 0.22), (0.05 + 0.0 + 0.155 + 1.0) / 4, rtol=1e-6
    )
    np.testing.assert_allclose(
        distance_to_success(jnp.array([0.22, 0.345]), 0.345, 0.22), 0.0, atol=1e-7
    )


def test_run_episodes_protocol_shapes_and_freezing():
    cfg = make_config(
        "td3",
        "none",
        "smoke",
        task={"targets": [[0.6, 0.0, 1.0], [-0.9, 0.0, 1.0]], "episode_time": 3.0},
    )
    params = make_train(cfg).env
    hover = jax.jit(lambda k: run_episodes(params, lambda o: jnp.zeros((o.shape[0], 4)), k, 3))
    out = hover(jax.random.PRNGKey(0))
    assert out["return"].shape == (2, 3) and out["positions"].shape[:2] == (2, 3)
    # hovering at the start: nothing moves, the episode ends on the time limit or stalls
    assert np.all((out["cause"] == CAUSE["time_limit"]) | (out["cause"] == CAUSE["stalled"]))
    assert np.all(out["length"] == out["valid"].sum(-1))
    np.testing.assert_allclose(out["final_distance"][0], 0.6, atol=0.02)
    np.testing.assert_allclose(out["final_distance"][1], 0.9, atol=0.02)
    summary = summarise(out, params)
    np.testing.assert_allclose(summary["dts"], ((0.6 - 0.345) + (0.9 - 0.345)) / 2, atol=0.02)
    assert summary["sr"] == 0.0 and summary["spl"] == 0.0


# ---- gating counters -----------------------------------------------------------------------
def test_updates_before_counts_gated_updates():
    cfg = make_config(
        "dqn",
        "none",
        "smoke",
        learning_starts=10,
        num_envs=1,
        agent={"train_freq": 4, "gradient_steps": 2},
    )
    # eligible iterations: 12, 16, 20, ... (>= 10 and multiples of 4)
    expected = [2 * sum(1 for i in range(t) if i >= 10 and i % 4 == 0) for t in range(40)]
    assert [int(updates_before(cfg, t)) for t in range(40)] == expected


# ---- seeds, reproducibility, trace count ----------------------------------------------------
@pytest.fixture(
    scope="module",
    params=[("td3", "none"), ("sac", "amelpred-sto")],
    ids=["td3", "sac-amelpredsto"],
)
def two_runs(request, tiny_training):
    """The session's tiny run and a second trainer of the same config run alike (its
    program comes from the compilation cache; its trace is counted)."""
    shared = tiny_training(*request.param)
    before = TRACE_COUNTS["chunk"]
    trainer = make_train(tiny_config(*request.param))
    state, logs = train_chunks(trainer, trainer.init(), TINY_CHUNKS)
    runs = [
        (shared.trainer, shared.states[TINY_CHUNKS], shared.logs[:TINY_CHUNKS]),
        (trainer, jax.device_get(state), logs),
    ]
    return runs, TRACE_COUNTS["chunk"] - before


def test_chunk_is_traced_once_per_trainer(two_runs):
    (_, (trainer, _, _)), traces = two_runs
    assert trainer.blocks_per_chunk == 2  # 4 calls of the block, 2 chunks, one trace
    assert traces == 1


def test_seeds_are_independent(two_runs):
    (_, state, logs), _ = two_runs[0]
    kernels = jax.tree.leaves(state.seeds.agent.params["actor"])
    kernels += jax.tree.leaves(state.seeds.agent.params["repr"])
    assert all(not np.allclose(k[0], k[1]) for k in kernels if k.ndim > 1)
    assert logs[-1]["losses"]["critic_loss"][0] != logs[-1]["losses"]["critic_loss"][1]
    assert not np.array_equal(
        state.seeds.buffer.data["action"][0], state.seeds.buffer.data["action"][1]
    )


def test_same_seed_is_bit_identical(two_runs):
    (_, s1, l1), (_, s2, l2) = two_runs[0]
    for a, b in zip(jax.tree.leaves((s1, l1)), jax.tree.leaves((s2, l2)), strict=True):
        np.testing.assert_array_equal(a, b)


def test_compiled_chunk_equals_its_blocks(tiny_training):
    """``Trainer.chunk`` (a chunk's blocks and their logs in one program) continues the
    run exactly as the blocks ``runner.run`` calls do."""
    run = tiny_training("td3", "none")
    trainer = make_train(tiny_config("td3", "none"))
    state = trainer.init()
    for chunk in range(TINY_CHUNKS):
        state, logs = trainer.chunk(state)
        want = run.logs[chunk]
        assert int(logs["updates"]) == int(want["updates"]) == (0, 100)[chunk]
        for a, b in zip(jax.tree.leaves(want), jax.tree.leaves(logs), strict=True):
            np.testing.assert_allclose(np.asarray(b), a, rtol=1e-6, atol=1e-7)
    for a, b in zip(jax.tree.leaves(run.states[TINY_CHUNKS]), jax.tree.leaves(state), strict=True):
        np.testing.assert_array_equal(np.asarray(b), a)


# ---- the host loop: outputs, resume, no silent overwrite -------------------------------------
@pytest.fixture(scope="module")
def straight_run(tiny_run_dir):
    return tiny_config("sac", "amelpred-det"), *tiny_run_dir("sac", "amelpred-det")


def test_run_directory_layout(straight_run):
    cfg, out, records = straight_run
    saved = json.loads((out / "config.json").read_text())
    assert saved["method"] == "SAC-AmelPredDet" and saved["preset"] == "smoke"
    assert [r["kind"] for r in lines(out)] == ["compile", "chunk", "chunk", "eval"]
    evals = np.load(out / "eval" / "step_0000200.npz")
    targets = len(TINY["task"]["targets"])
    assert evals["success"].shape == (2, targets, 1)
    assert evals["positions"].shape[:3] == (2, targets, 1)
    assert np.all(evals["valid"].sum(-1) == evals["length"])
    assert (out / "checkpoints").is_dir()


def test_resume_gives_the_same_metrics(straight_run, tmp_path):
    cfg, _, straight = straight_run
    runner.run(cfg, tmp_path, progress=False, checkpoint_every=1, stop_after=1)
    _, resumed = runner.run(cfg, tmp_path, progress=False, checkpoint_every=1, resume=True)
    assert deterministic(lines(tmp_path)) == deterministic(straight)
    assert [r["chunk"] for r in resumed if r["kind"] == "chunk"] == [2]


def test_existing_run_is_never_overwritten(straight_run):
    cfg, out, _ = straight_run
    before = (out / "metrics.jsonl").read_text()
    code = cli.main(
        [
            "train",
            "--algo",
            "sac",
            "--repr",
            "amelpred-det",
            "--preset",
            "smoke",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 2
    assert (out / "metrics.jsonl").read_text() == before


def test_eval_command_restores_the_checkpoint(straight_run, capsys, tmp_path):
    _, out, records = straight_run
    assert cli.main(["eval", str(out), "--out", str(tmp_path / "e.npz")]) == 0
    printed = capsys.readouterr().out
    last = [r for r in records if r["kind"] == "eval"][-1]
    assert f"SR {np.mean(last['sr']):.3f}" in printed
    assert np.load(tmp_path / "e.npz")["return"].shape == (2, len(TINY["task"]["targets"]), 1)


# ---- command-line validation ---------------------------------------------------------------
@pytest.mark.parametrize(
    "argv,reason",
    [
        (["--algo", "dqn", "--repr", "spr"], "cannot be combined with DQN"),
        (["--algo", "dqn", "--repr", "ni"], "cannot be combined with DQN"),
        (["--steps", "0"], "must be > 0"),
        (["--learning-starts", "999999"], "would never learn"),
        (["--batch-size", "512", "--buffer-size", "256"], "batch size"),
        (["--seeds", "-1"], "must be > 0"),
        (["--algo", "ppo"], "invalid choice"),
        (["--eval-chunks", "99"], "eval_chunks"),
    ],
)
def test_invalid_input_exits_2_before_compiling(argv, reason, capsys, tmp_path):
    before = dict(TRACE_COUNTS)
    code = cli.main(["train", *argv, "--out", str(tmp_path / "r"), "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert reason in err[-1]
    assert dict(TRACE_COUNTS) == before
    assert not (tmp_path / "r").exists()


# ---- learning on a simple variant of the task ---------------------------------------------
NEAR_TARGET = {"targets": [[0.6, 0.0, 1.0]], "episode_time": 12.0}


#: Random-policy draws behind the margin, and its width in standard errors: a random
#: policy's mean over as many seeds passes with probability ~0.6 % (one-sided, normal).
#: Measured (2-core dev CPU, 2026-12-17; mean over 3 seeds vs threshold): return DQN
#: -2.6 vs -4.6, TD3 -7.1 vs -10.8, SAC -2.9 vs -10.8; DTS DQN 0.09 vs 0.39, TD3 0.28
#: vs 0.64, SAC 0.13 vs 0.64 (random: return -8.0 +/- 2.4 discrete, -14.1 +/- 2.3
#: continuous; DTS 0.62 +/- 0.16, 0.95 +/- 0.22 per seed of 4 episodes).
RANDOM_DRAWS, MARGIN_SE = 32, 2.5


def _random_draws(env, discrete, trials, draws):
    """The random policy (one uniform random action per episode: as the trained policy
    is deterministic, so is each draw) evaluated ``draws`` times like one trained seed
    (``trials`` episodes per target): summaries of shape (draws,)."""

    def evaluate(key):
        def policy(obs):
            k = jax.random.fold_in(key, obs.shape[0])
            if discrete:
                return jax.random.randint(k, (obs.shape[0],), 0, 9)
            return jax.random.uniform(k, (obs.shape[0], 4), minval=-1.0, maxval=1.0)

        return run_episodes(env, policy, jax.random.fold_in(key, 1), trials)

    keys = jax.random.split(jax.random.PRNGKey(1), draws)
    return summarise(jax.jit(jax.vmap(evaluate))(keys), env)


def beats_random(trained, random, seeds, k=MARGIN_SE):
    """Whether the mean over ``seeds`` trained seeds (``trained``: per-seed means) lies
    beyond what the mean of as many random-policy seeds reaches by chance: the random
    draws' mean + ``k`` standard errors of a ``seeds``-seed mean (higher is better).
    Returns (verdict, trained mean, threshold)."""
    threshold = np.mean(random) + k * np.std(random, ddof=1) / np.sqrt(seeds)
    return bool(np.mean(trained) > threshold), float(np.mean(trained)), float(threshold)


def test_the_random_margin_on_hand_values():
    # draws 0, 1, 2, 3: mean 1.5, sample std sqrt(5/3) = 1.291; for 3 seeds one SE is
    # 1.291 / sqrt(3) = 0.745, so at k = 3 the threshold is 1.5 + 3 x 0.745 = 3.736
    verdict, mean, threshold = beats_random([3.8, 3.8, 3.8], [0, 1, 2, 3], 3, k=3.0)
    assert verdict and mean == pytest.approx(3.8) and threshold == pytest.approx(3.7361, abs=1e-4)
    assert not beats_random([3.7, 3.7, 3.7], [0, 1, 2, 3], 3, k=3.0)[0]
    # more seeds, a narrower margin: 1.5 + 3 x 1.291 / sqrt(12) = 2.618
    assert beats_random([3.7] * 12, [0, 1, 2, 3], 12, k=3.0)[0]
    # the default k = 2.5: 1.5 + 2.5 x 0.745 = 3.363
    assert beats_random([3.4] * 3, [0, 1, 2, 3], 3)[0]
    assert not beats_random([3.3] * 3, [0, 1, 2, 3], 3)[0]
    # lower is better (DTS): negated
    assert beats_random(-np.array([0.1, 0.2]), -np.array([0.9, 1.0, 1.1]), 2)[0]


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["dqn", "td3", "sac"])
def test_smoke_training_beats_random_policy(algo):
    # Adam at 1e-3 (TD3's default) for all three: SB3's DQN 1e-4 and SAC 3e-4 are rates
    # for 10^5-10^6 steps, and at 8 000 they leave the verdict to the seed. Base seeds
    # 0/1/2 (mean return): DQN -7.9/-1.7/-5.3 at 1e-4, 8.0/1.1/1.0 at 1e-3; SAC
    # -8.8/-12.6/-10.5 (DTS 0.46/0.47/0.46) at 3e-4, -6.2/-2.0/-2.8 (DTS 0.30/0.07/0.05)
    # at 1e-3; TD3 -9.0/-6.5/-2.9. Its own shape (8 000 steps, 12 s episodes near one
    # target): learning needs far more updates than the TINY run's 100.
    agent = {"batch_size": 128, "hidden": (64, 64), "gradient_steps": 2, "lr": 1e-3}
    if algo == "dqn":
        agent.update(target_update_interval=250, train_freq=1)
    cfg = make_config(
        algo,
        "none",
        "smoke",
        agent=agent,
        task=NEAR_TARGET,
        num_seeds=3,
        num_envs=4,
        total_steps=8000,
        chunk_steps=2000,
        learning_starts=500,
        buffer_capacity=16384,
        eval_chunks=(4,),
        eval_trials=4,
    )
    trainer = make_train(cfg)
    _, _, evals = jax.jit(trainer.train)()
    trained = summarise(evals[-1], trainer.env)
    # The verdict is over the seeds' mean against the random policy's spread at the same
    # number of seeds and episodes, not one seed against a fixed number: a CPU whose
    # float round-off moves one seed still leaves the mean beyond the margin.
    random = _random_draws(trainer.env, trainer.env.discrete, cfg.eval_trials, RANDOM_DRAWS)
    assert trained["return"].shape == (3,) and random["return"].shape == (RANDOM_DRAWS,)
    verdict = beats_random(trained["return"], random["return"], cfg.num_seeds)
    assert verdict[0], ("return: trained mean, threshold", verdict[1:], trained["return"])
    verdict = beats_random(-trained["dts"], -random["dts"], cfg.num_seeds)
    assert verdict[0], ("-DTS: trained mean, threshold", verdict[1:], trained["dts"])
