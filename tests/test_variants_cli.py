"""``--task NAME`` at the command line: training and evaluating under a task variant at
smoke size on the CPU, a paper-task run evaluated under a variant (robustness), and
one-line exit-2 errors for bad names and incompatible observations, and the
scripts that wrote ``results/variants/`` (``benchmarks.variants_stress``: a stronger
level's record; ``benchmarks.variants_table``: the table's row)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from tiny_runs import TINY

from benchmarks import variants_stress, variants_table
from jaxogn.cli import grid
from jaxogn.cli import main as cli


def _one_line_exit_2(capsys, code, *names, usage=False):
    """Exit 2 and one line of reason (after argparse's usage lines when ``usage``)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and (usage or len(err) == 1), err
    assert err[0].startswith("usage:") if usage else True
    for name in names:
        assert name in err[-1], err
    assert "Traceback" not in err[-1]


@pytest.fixture(scope="module")
def paper_run(tiny_run_dir, tmp_path_factory):
    """A copy of the session's TINY td3 run (the stress script writes into it)."""
    out = tmp_path_factory.mktemp("variants") / "paper"
    shutil.copytree(tiny_run_dir("td3", "none")[0], out)
    return out


@pytest.mark.slow
def test_train_and_eval_under_the_wind_task_at_smoke_size(tmp_path, capsys):
    out = tmp_path / "wind"
    argv = ["train", "--repr", "none", "--preset", "smoke", "--task", "wind"]
    assert cli.main([*argv, "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["task"] == {"wind": {}}
    assert "SR" in capsys.readouterr().out
    assert cli.main(["eval", str(out), "--task", "wind"]) == 0
    assert "TD3 @ step 2000: SR" in capsys.readouterr().out


def test_a_paper_run_evaluates_under_wind_and_moving_targets(paper_run, capsys, tmp_path):
    for task in ("wind", "moving-target", "randomised"):
        npz = tmp_path / f"{task}.npz"
        assert cli.main(["eval", str(paper_run), "--task", task, "--out", str(npz)]) == 0
        assert "SR" in capsys.readouterr().out
        # the run's protocol is kept: its two targets, not the paper's 24
        np.testing.assert_allclose(np.load(npz)["targets"], TINY["task"]["targets"], atol=1e-6)


def test_a_paper_run_cannot_be_evaluated_with_the_ranger_inputs(paper_run, capsys):
    code = cli.main(["eval", str(paper_run), "--task", "obstacles"])
    _one_line_exit_2(capsys, code, "--task obstacles observes 23 inputs", "takes 18")


@pytest.mark.parametrize("command", ["train", "eval"])
def test_a_bad_task_name_exits_2_with_one_line(paper_run, capsys, command):
    argv = ["train"] if command == "train" else ["eval", str(paper_run)]
    code = cli.main([*argv, "--task", "gale"])
    _one_line_exit_2(capsys, code, "--task", "invalid choice: 'gale'", usage=True)


def test_grid_rejects_a_bad_task_name(capsys):
    with pytest.raises(SystemExit) as e:
        grid.main(["--task", "gale"])
    assert e.value.code == 2
    assert "invalid choice: 'gale'" in capsys.readouterr().err


def test_a_stronger_level_is_evaluated_and_tabled(paper_run, monkeypatch):
    level = {"wind-1.0-1.5": {"wind": {"speed": (1.0, 1.5)}}}
    monkeypatch.setitem(variants_stress.LEVELS, (), level)
    assert variants_stress.main(paper_run) == 0
    record = json.loads((paper_run / "wind-1.0-1.5.npz.json").read_text())
    sr = np.asarray(record["sr"])
    assert sr.shape == (TINY["num_seeds"],) and np.all((sr >= 0) & (sr <= 1))
    rows = variants_table.table(paper_run.parent).splitlines()
    row = next(r for r in rows if "| wind-1.0-1.5 |" in r)
    assert row.startswith(f"| TD3 | paper | wind-1.0-1.5 | {sr.mean():.3f} [")


def test_stress_without_levels_for_the_task_exits_2(paper_run, monkeypatch, capsys):
    monkeypatch.delitem(variants_stress.LEVELS, ())
    code = variants_stress.main(paper_run)
    _one_line_exit_2(capsys, code, "no stronger levels for a run trained on ()")
