"""The checked-in paper-grid records regenerate their report: ``jaxogn report`` on
``results/paper-grid/<method>/`` as committed writes every table of the checked-in
report byte for byte and every figure it embeds.

The records were trimmed to keep the repository small: each evaluation file keeps its
per-episode arrays (success, return, path length, final distance, length, cause) and the
targets and start; the trajectory arrays (positions, yaw, valid) are kept only where a
figure draws them, at the last checkpoint of the trajectory figures' method (TD3-AmelPredDet, the
highest IQM). This test is what shows that the trim lost nothing the report uses.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from jaxogn.analysis.runs import TRAJECTORY_ARRAYS
from jaxogn.cli.main import main
from jaxogn.methods import Method
from jaxogn.training.evaluate import EPISODE_FIELDS

GRID = Path(__file__).parents[1] / "results" / "paper-grid"
METHODS = sorted(p.name for p in GRID.iterdir() if (p / "metrics.jsonl").exists())
#: The one evaluation file that keeps its trajectories (the report's trajectory figures).
TRAJECTORIES = GRID / "td3-amelpreddet" / "eval" / "step_0450000.npz"


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    """The report of the records as committed, at the report's default settings (the
    checked-in report's command)."""
    out = tmp_path_factory.mktemp("paper-grid") / "report"
    runs = [str(GRID / m) for m in METHODS]
    assert main(["report", *runs, "--out", str(out)]) == 0
    return out


def test_records_are_checked_in():
    assert {"td3", "td3-amelpredsto"} <= set(METHODS)
    for method in METHODS:
        config = json.loads((GRID / method / "config.json").read_text())
        assert config["total_steps"] == 450_000 and config["preset"] == "paper"
        assert len(list((GRID / method / "eval").glob("step_*.npz"))) == 5


def test_trajectories_are_kept_only_where_a_figure_draws_them():
    for f in sorted(GRID.glob("*/eval/step_*.npz")):
        with np.load(f) as d:
            assert {*EPISODE_FIELDS, "step", "targets", "start"} <= set(d.files), f
            kept = set(TRAJECTORY_ARRAYS) & set(d.files)
        assert kept == (set(TRAJECTORY_ARRAYS) if f == TRAJECTORIES else set()), f


@pytest.mark.slow
def test_every_table_of_the_checked_in_report_is_regenerated(regenerated):
    want = sorted((GRID / "report" / "tables").glob("*.csv"))
    assert want
    for table in want:
        assert (regenerated / "tables" / table.name).read_bytes() == table.read_bytes(), table


@pytest.mark.slow
def test_every_figure_of_the_checked_in_report_is_regenerated(regenerated):
    want = {p.name for p in (GRID / "report" / "figures").glob("*.png")}
    got = {p.name for p in (regenerated / "figures").glob("*.png")}
    assert want and want <= got
    text = (regenerated / "report.md").read_text()
    assert "TD3-AmelPredDet (highest IQM), seed 0, last checkpoint" in text
    for name in want:
        assert f"figures/{name}" in text
        with Image.open(regenerated / "figures" / name) as im:
            assert im.size[0] > 100 and im.size[1] > 100


@pytest.mark.slow
def test_regenerated_numbers_are_those_of_the_records(regenerated):
    """SR at the last checkpoint: the report's table against the eval npz's success
    flags averaged by hand (first over trials and targets per seed, then over seeds)."""
    text = (regenerated / "report.md").read_text()
    for method in METHODS:
        with np.load(GRID / method / "eval" / "step_0450000.npz") as d:
            success = d["success"]
            per_seed = success.reshape(success.shape[0], -1).mean(1)
        name = re.escape(Method.parse(method).name)
        row = re.search(rf"^\| {name} \| 450 000 \| ([0-9.]+) ± ([0-9.]+) \|", text, re.M)
        assert row, f"no metrics row for {method}"
        # the table prints one decimal: the half-way case may round up
        assert float(row.group(1)) == pytest.approx(100 * per_seed.mean(), abs=0.0501)
        assert float(row.group(2)) == pytest.approx(100 * per_seed.std(), abs=0.0501)
