"""Hyperparameter sweeps: parsing and validation, every point in one compiled program,
equal to the separate runs, and outputs that ``jaxogn eval`` and ``report`` read.

Points train side by side in one program of 6 runs while a separate run has 2, so
XLA:CPU rounds some float32 reductions differently (see ``multidevice_checks.py``);
metrics are compared after 100 updates within ``CLOSE``, and every comparison also
checks that the tolerance tells the points apart.
"""

import dataclasses

import jax
import numpy as np
import pytest
from tiny_runs import CLOSE, TINY, deterministic, lines, per_seed

from jaxogn.analysis.runs import load_run
from jaxogn.cli import main as cli
from jaxogn.config import ConfigError, make_config
from jaxogn.experiment import runner
from jaxogn.experiment.rundir import RunDirError, read_config, read_sweep
from jaxogn.training.sweep import SWEEPABLE, expand, parse_sweep
from jaxogn.training.trainer import TRACE_COUNTS, make_train

#: Three learning rates, each with gamma 0.9 (a value held in the agent state).
SWEEP = {"lr": [1e-4, 1e-3, 3e-3], "gamma": [0.9]}
POINTS = ("lr=0.0001,gamma=0.9", "lr=0.001,gamma=0.9", "lr=0.003,gamma=0.9")


# ---- parsing and validation (no compilation) ----------------------------------------
def test_parse_sweep():
    assert parse_sweep("lr=1e-4,3e-4,1e-3") == {"lr": [1e-4, 3e-4, 1e-3]}
    assert parse_sweep("lr=1e-4,3e-4;tau=0.005 repr_coef=0,2") == {
        "lr": [1e-4, 3e-4],
        "tau": [0.005],
        "repr_coef": [0.0, 2.0],
    }
    assert parse_sweep("repr_target_sample=1,0 repr_min_std=1e-5,0.1") == {
        "repr_target_sample": [1.0, 0.0],
        "repr_min_std": [1e-5, 0.1],
    }
    assert SWEEPABLE == (
        "lr",
        "repr_lr",
        "tau",
        "repr_tau",
        "repr_coef",
        "gamma",
        "repr_min_std",
        "repr_target_sample",
        "repr_separate_samples",
        "repr_critic_grad",
        "repr_target_delayed",
        "authors_init",
        "success_truncates",
        "authors_reward",
        "authors_success",
        "still_consecutive",
        "normalise_obs",
    )


def test_parse_arms():
    assert parse_sweep("base | lr=1e-4 | lr=1e-4;tau=0.01") == [
        {},
        {"lr": 1e-4},
        {"lr": 1e-4, "tau": 0.01},
    ]
    for bad, reason in (
        ("base | base", "twice"),
        ("base | lr=1e-4,3e-4", "one value per name"),
        ("base | nope=1", "cannot sweep"),
        ("base | success_truncates=2", "0 or 1"),
    ):
        with pytest.raises(ConfigError, match=reason):
            parse_sweep(bad)


def test_arms_expand_to_labelled_points_and_task_switches_need_ogn():
    config = make_config("td3", "none", "smoke")
    points = expand(config, [{}, {"success_truncates": 1.0}, {"authors_init": 1.0}])
    assert [name for name, _ in points] == ["base", "success_truncates=1.0", "authors_init=1.0"]
    assert points[0][1] == config
    assert points[1][1].task == {"success_truncates": True}
    assert points[2][1].agent.authors_init is True
    other = make_config("td3", "none", "smoke", env="gymnax:Pendulum-v1")
    with pytest.raises(ConfigError, match="needs the OGN env"):
        expand(other, [{}, {"normalise_obs": 0.0}])


@pytest.mark.parametrize(
    "text,reason",
    [
        ("", "empty sweep; expected NAME=V1,V2,..."),
        ("lr", "expected NAME=V1,V2,... with NAME one of lr, repr_lr, tau"),
        ("beta=1", "cannot sweep 'beta'; sweepable: lr, repr_lr, tau, repr_tau, repr_coef, gamma"),
        ("lr=1e-4,fast", "sweep lr: 'fast' is not a number"),
        ("lr=1e-4,,1e-3", "sweep lr: '' is not a number"),
        ("lr=1e-4;lr=1e-3", "sweep names 'lr' twice"),
        ("lr=1e-4,1e-4", "sweep lr lists a value twice"),
        ("tau=nan", "sweep tau: values must be finite numbers"),
        ("repr_target_sample=1,0.5", "sweep repr_target_sample: values must be 0 or 1"),
    ],
)
def test_parse_sweep_errors_are_one_line(text, reason):
    with pytest.raises(ConfigError) as e:
        parse_sweep(text)
    assert reason in str(e.value) and "\n" not in str(e.value)


def test_expand_is_the_product_of_validated_points():
    cfg = make_config("sac", "amelpred-sto", "smoke")
    points = expand(cfg, {"lr": [1e-4, 1e-3], "repr_tau": [0.99, 0.995]})
    assert [name for name, _ in points] == [
        "lr=0.0001,repr_tau=0.99",
        "lr=0.0001,repr_tau=0.995",
        "lr=0.001,repr_tau=0.99",
        "lr=0.001,repr_tau=0.995",
    ]
    _, third = points[2]
    assert third.agent.lr == 1e-3 and third.repr.tau == 0.99
    unchanged = dataclasses.replace(
        third,
        agent=dataclasses.replace(third.agent, lr=cfg.agent.lr),
        repr=dataclasses.replace(third.repr, tau=cfg.repr.tau),
    )
    assert unchanged == cfg
    assert expand(cfg, None) == (("", cfg),)


@pytest.mark.parametrize(
    "algo,repr_kind,sweep,reason",
    [
        ("td3", "none", {"lr": [1e-3, -0.1]}, "sweep lr=-0.1: lr must be > 0, got -0.1"),
        ("td3", "none", {"tau": [1.5]}, "sweep tau=1.5: tau must be in (0, 1], got 1.5"),
        ("dqn", "none", {"gamma": [0.0]}, "sweep gamma=0.0: gamma must be in (0, 1]"),
        ("td3", "none", {"repr_lr": [1e-3]}, "sweeping repr_lr needs a representation"),
        ("sac", "spr", {"repr_coef": [-1.0]}, "sweep repr_coef=-1.0: repr_coef must be >= 0"),
        ("sac", "spr", {"repr_tau": [0.0]}, "repr tau must be in (0, 1]"),
    ],
)
def test_bad_sweeps_fail_before_compiling_or_writing(algo, repr_kind, sweep, reason, tmp_path):
    cfg = make_config(algo, repr_kind, "smoke")
    before = dict(TRACE_COUNTS)
    for attempt in (
        lambda: make_train(cfg, sweep=sweep),
        lambda: runner.run(cfg, tmp_path / "out", sweep=sweep, progress=False),
    ):
        with pytest.raises(ConfigError) as e:
            attempt()
        assert reason in str(e.value) and "\n" not in str(e.value)
    assert dict(TRACE_COUNTS) == before
    assert not (tmp_path / "out").exists()


# ---- one program for every point == the separate runs --------------------------------
@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The sweep in one program, and each point as its own run (same seeds)."""
    cfg = make_config("td3", "none", "smoke", **TINY)
    root = tmp_path_factory.mktemp("sweep")
    state, records = runner.run(cfg, root / "sweep", sweep=SWEEP, progress=False)
    separate = {}
    for name, lr in zip(POINTS, SWEEP["lr"], strict=True):
        point = dataclasses.replace(cfg, agent=dataclasses.replace(cfg.agent, lr=lr, gamma=0.9))
        runner.run(point, root / name, progress=False)
        separate[name] = point
    return cfg, root, state, records, separate


def test_sweep_equals_separate_runs_value_for_value(swept):
    _, root, state, _, separate = swept
    np.testing.assert_array_equal(
        state.seeds.agent.hparams["lr"], np.float32([1e-4, 1e-4, 1e-3, 1e-3, 3e-3, 3e-3])
    )
    np.testing.assert_array_equal(state.seeds.agent.hparams["gamma"], np.float32([0.9] * 6))
    for name in POINTS:
        assert read_config(root / "sweep" / name / "config.json") == separate[name]
        mine, alone = deterministic(lines(root / "sweep" / name)), deterministic(lines(root / name))
        assert [sorted(r) for r in mine] == [sorted(r) for r in alone]
        np.testing.assert_allclose(per_seed(mine), per_seed(alone), **CLOSE)
        for k in ("return", "final_distance", "path_length"):
            np.testing.assert_allclose(
                np.load(root / "sweep" / name / "eval" / "step_0000200.npz")[k],
                np.load(root / name / "eval" / "step_0000200.npz")[k],
                **CLOSE,
            )
    # the tolerance tells the learning rates apart
    first = per_seed(deterministic(lines(root / "sweep" / POINTS[0])))
    assert not np.allclose(first, per_seed(deterministic(lines(root / POINTS[2]))), **CLOSE)


def test_sweep_outputs_side_by_side(swept, capsys):
    cfg, root, _, records, _ = swept
    out = root / "sweep"
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [*POINTS, "checkpoints", "sweep.json", "sweep.md", "sweep.csv"]
    )
    spec = read_sweep(out)
    assert spec["points"] == list(POINTS) and spec["config"] == cfg
    assert spec["sweep"] == {"lr": [1e-4, 1e-3, 3e-3], "gamma": [0.9]}
    table = (out / "sweep.md").read_text()
    for name in POINTS:
        evals = [r for r in lines(out / name) if r["kind"] == "eval"]
        sr, ret = np.asarray(evals[-1]["sr"]), np.asarray(evals[-1]["return"])
        row = f"| {name} | 200 | {np.mean(sr):.3f} +/- {np.std(sr):.3f} |"
        assert row in table and f"{np.mean(ret):.3f} +/- {np.std(ret):.3f}" in table
    assert len((out / "sweep.csv").read_text().splitlines()) == 1 + len(POINTS)
    assert {r["sweep"] for r in records} == set(POINTS)
    runs = [load_run(out / name) for name in POINTS]
    assert len({r.method for r in runs}) == 3 and runs[0].method == f"TD3 {POINTS[0]}"
    assert all(r.mean_returns.shape == (2, 2, 1) for r in runs)


def test_eval_restores_one_point_of_the_sweep(swept, capsys):
    _, root, _, _, separate = swept
    point = root / "sweep" / POINTS[1]
    trainer, state, chunk = runner.restore(point)
    assert trainer.config == separate[POINTS[1]] and chunk == 2
    np.testing.assert_array_equal(state.seeds.agent.hparams["lr"], np.float32([1e-3, 1e-3]))
    record = runner.eval_record(trainer, jax.device_get(trainer.evaluate(state)), chunk, 200)
    saved = [r for r in lines(point) if r["kind"] == "eval"][-1]
    for k in ("sr", "spl", "dts", "return"):
        np.testing.assert_allclose(record[k], saved[k], **CLOSE)
    assert cli.main(["eval", str(point)]) == 0
    assert f"@ step 200: SR {np.mean(saved['sr']):.3f}" in capsys.readouterr().out


def test_existing_sweep_is_never_overwritten(swept):
    cfg, root, _, _, _ = swept
    before = (root / "sweep" / POINTS[0] / "metrics.jsonl").read_text()
    with pytest.raises(RunDirError, match="already holds a run"):
        runner.run(cfg, root / "sweep", sweep=SWEEP, progress=False)
    with pytest.raises(RunDirError, match="same config and sweep"):
        runner.run(cfg, root / "sweep", sweep={"lr": [1e-4]}, progress=False, resume=True)
    with pytest.raises(RunDirError, match="holds a single run, not a sweep"):
        runner.run(cfg, root / POINTS[0], sweep=SWEEP, progress=False, resume=True)
    assert (root / "sweep" / POINTS[0] / "metrics.jsonl").read_text() == before
