"""``jaxogn report LABEL=RUN ...``: two runs of one method side by side."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from jaxogn.cli import report as report_cli
from jaxogn.config import make_config
from jaxogn.task.params import target_grid

SEEDS, TRIALS, T = 2, 2, 4


def write_td3_run(path, mean_return: float):
    """A TD3 run directory of one checkpoint (step 1000) whose every episode returns
    ``mean_return`` and succeeds."""
    cfg = make_config("td3", "none", "smoke", num_seeds=SEEDS)
    (path / "eval").mkdir(parents=True)
    (path / "config.json").write_text(json.dumps({**cfg.to_dict(), "method": cfg.method}))
    shape = (SEEDS, 24, TRIALS)
    targets = target_grid().astype(np.float32)
    positions = np.broadcast_to(targets[None, :, None, None, :], (*shape, T, 3))
    np.savez_compressed(
        path / "eval" / "step_0001000.npz",
        **{
            "return": np.full(shape, mean_return, np.float32),
            "length": np.full(shape, T, np.int32),
            "success": np.ones(shape, bool),
            "final_distance": np.zeros(shape, np.float32),
            "path_length": np.ones(shape, np.float32),
            "cause": np.ones(shape, np.int32),
            "positions": positions.astype(np.float16),
            "yaw": np.zeros((*shape, T), np.float16),
            "valid": np.ones((*shape, T), bool),
            "targets": targets,
            "start": np.array([0.0, 0.0, 1.0], np.float32),
            "step": np.asarray(1000),
        },
    )
    line = {"kind": "eval", "chunk": 1, "step": 1000, "sr": [1.0] * SEEDS, "spl": [1.0] * SEEDS}
    line.update({"dts": [0.0] * SEEDS, "return": [mean_return] * SEEDS})
    (path / "metrics.jsonl").write_text(json.dumps(line) + "\n")
    return path


@pytest.fixture(scope="module")
def two_td3_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("labels")
    return write_td3_run(root / "old", 2.0), write_td3_run(root / "new", 4.0), root


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_unlabelled_runs_of_one_method_are_refused_with_the_fix(two_td3_runs, capsys):
    old, new, root = two_td3_runs
    assert report_cli.main([str(old), str(new), "--out", str(root / "r0")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "both 'TD3'" in err and "A=RUN_DIR" in err


def test_labelled_runs_compare_side_by_side(two_td3_runs, capsys):
    old, new, root = two_td3_runs
    out = root / "r1"
    argv = [f"before={old}", f"after={new}", "--pair", "after:before", "--out", str(out)]
    assert report_cli.main([*argv, "--reps", "50"]) == 0
    # No run is labelled TD3 (the normaliser): scores divide by the best mean, 4.0.
    rows = [r for r in _rows(out / "tables" / "aggregates.csv") if r["metric"] == "IQM"]
    assert {r["method"]: float(r["estimate"]) for r in rows} == {"before": 0.5, "after": 1.0}
    (poi,) = _rows(out / "tables" / "improvement.csv")
    assert (poi["x"], poi["y"], float(poi["probability"])) == ("after", "before", 1.0)
    text = (out / "report.md").read_text()
    assert "before (TD3)" in text and "after (TD3)" in text


def test_a_bad_label_is_one_line_exit_2(two_td3_runs, capsys):
    old, _, root = two_td3_runs
    assert report_cli.main([f"={old}", "--out", str(root / "r2")]) == 2
    assert "LABEL=RUN_DIR" in capsys.readouterr().err
