"""The compiled train loop: seeds, reproducibility, trace count, resume, evaluation
metrics, learning on a simple variant of the task, and the command line."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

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

SMOKE = dict(
    num_seeds=2,
    total_steps=600,
    chunk_steps=200,
    learning_starts=100,
    buffer_capacity=512,
    eval_chunks=(3,),
    eval_trials=1,
)


def _deterministic(records):
    """Metrics records without wall-clock fields."""
    drop = {"seconds", "steps_per_s", "updates_per_s"}
    return [
        {k: v for k, v in r.items() if k not in drop} for r in records if r["kind"] != "compile"
    ]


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
def two_runs(request):
    cfg = make_config(*request.param, "smoke", **SMOKE)
    before = TRACE_COUNTS["chunk"]
    runs = []
    for _ in range(2):
        trainer = make_train(cfg)
        state = trainer.init()
        logs = []
        for _ in range(cfg.num_chunks):
            state, log = trainer.chunk(state)
            logs.append(jax.device_get(log))
        runs.append((trainer, state, logs))
    return runs, TRACE_COUNTS["chunk"] - before


def test_chunk_is_traced_once_per_trainer(two_runs):
    runs, traces = two_runs
    assert traces == len(runs)  # 3 chunks each, one trace per trainer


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


# ---- the host loop: outputs, resume, no silent overwrite -------------------------------------
@pytest.fixture(scope="module")
def straight_run(tmp_path_factory):
    cfg = make_config("sac", "amelpred-det", "smoke", **SMOKE)
    out = tmp_path_factory.mktemp("straight")
    _, records = runner.run(cfg, out, progress=False, checkpoint_every=1)
    return cfg, out, records


def test_run_directory_layout(straight_run):
    cfg, out, records = straight_run
    saved = json.loads((out / "config.json").read_text())
    assert saved["method"] == "SAC-AmelPredDet" and saved["preset"] == "smoke"
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["kind"] for r in lines] == ["compile", "chunk", "chunk", "chunk", "eval"]
    evals = np.load(out / "eval" / "step_0000600.npz")
    assert evals["success"].shape == (2, 24, 1)
    assert evals["positions"].shape[:3] == (2, 24, 1)
    assert np.all(evals["valid"].sum(-1) == evals["length"])
    assert (out / "checkpoints").is_dir()


def test_resume_gives_the_same_metrics(straight_run, tmp_path):
    cfg, _, straight = straight_run
    runner.run(cfg, tmp_path, progress=False, checkpoint_every=1, stop_after=2)
    _, resumed = runner.run(cfg, tmp_path, progress=False, checkpoint_every=1, resume=True)
    all_records = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert _deterministic(all_records) == _deterministic(straight)
    assert [r["chunk"] for r in resumed if r["kind"] == "chunk"] == [3]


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
    assert np.load(tmp_path / "e.npz")["return"].shape == (2, 24, 1)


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


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["dqn", "td3", "sac"])
def test_smoke_training_beats_random_policy(algo):
    # Adam at 1e-3 (TD3's default) for all three: SB3's DQN 1e-4 and SAC 3e-4 are rates
    # for 10^5-10^6 steps, and at 8 000 they leave the verdict to the seed. Base seeds
    # 0/1/2 (mean return; needed: DQN > -6.1, SAC > -11.4): DQN -7.9/-1.7/-5.3 at 1e-4,
    # 8.0/1.1/1.0 at 1e-3; SAC -8.8/-12.6/-10.5 (DTS 0.46/0.47/0.46, needed < 0.465) at
    # 3e-4, -6.2/-2.0/-2.8 (DTS 0.30/0.07/0.05) at 1e-3; TD3 -9.0/-6.5/-2.9.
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

    def random_policy(obs):
        key = jax.random.PRNGKey(obs.shape[0])
        if trainer.env.discrete:
            return jax.random.randint(key, (obs.shape[0],), 0, 9)
        return jax.random.uniform(key, (obs.shape[0], 4), minval=-1.0, maxval=1.0)

    baseline = summarise(
        jax.jit(lambda k: run_episodes(trainer.env, random_policy, k, 16))(jax.random.PRNGKey(1)),
        trainer.env,
    )
    assert np.mean(trained["return"]) > baseline["return"] + 2.5
    assert np.mean(trained["dts"]) < 0.5 * baseline["dts"]
