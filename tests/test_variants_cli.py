"""``--task NAME`` at the command line: training and evaluating under a task variant at
smoke size on the CPU, a paper-task run evaluated under a variant (robustness), and
one-line exit-2 errors for bad names and incompatible observations."""

from __future__ import annotations

import json

import pytest
from tiny_runs import TINY

from jaxogn.cli import grid
from jaxogn.cli import main as cli
from jaxogn.config import make_config
from jaxogn.experiment import runner


def _one_line_exit_2(capsys, code, *names, usage=False):
    """Exit 2 and one line of reason (after argparse's usage lines when ``usage``)."""
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and (usage or len(err) == 1), err
    assert err[0].startswith("usage:") if usage else True
    for name in names:
        assert name in err[-1], err
    assert "Traceback" not in err[-1]


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("variants") / "paper"
    runner.run(make_config("td3", "none", "smoke", **TINY), out, progress=False)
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
        assert "SR" in capsys.readouterr().out and npz.exists()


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
