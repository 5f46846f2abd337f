"""The checked-in paper-grid records regenerate their report: ``jaxogn report`` on a
tiny copy of ``results/paper-grid/<method>/`` (its first 2 seeds) writes report.md with
every figure the checked-in report has, and its numbers are those of the records."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from jaxogn.cli.main import main
from jaxogn.methods import Method

GRID = Path(__file__).parents[1] / "results" / "paper-grid"
METHODS = sorted(p.name for p in GRID.iterdir() if (p / "metrics.jsonl").exists())
SEEDS = 2


def _trim(value, seeds: int):
    """Per-seed lists (length = the run's seeds) cut to the first ``SEEDS``."""
    if isinstance(value, dict):
        return {k: _trim(v, seeds) for k, v in value.items()}
    if isinstance(value, list) and len(value) == seeds:
        return value[:SEEDS]
    return value


def tiny_copy(src: Path, dst: Path) -> None:
    """config (seeds set to 2), metrics.jsonl and eval npz of the first 2 seeds."""
    config = json.loads((src / "config.json").read_text())
    seeds = config["num_seeds"]
    config["num_seeds"] = SEEDS
    dst.mkdir(parents=True)
    (dst / "config.json").write_text(json.dumps(config))
    lines = [json.loads(line) for line in (src / "metrics.jsonl").open()]
    (dst / "metrics.jsonl").write_text("".join(json.dumps(_trim(r, seeds)) + "\n" for r in lines))
    (dst / "eval").mkdir()
    for npz in sorted((src / "eval").glob("*.npz")):
        with np.load(npz) as d:
            arrays = {k: d[k][:SEEDS] if d[k].ndim >= 3 else d[k] for k in d.files}
        np.savez_compressed(dst / "eval" / npz.name, **arrays)


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper-grid")
    for method in METHODS:
        tiny_copy(GRID / method, root / method)
    out = root / "report"
    runs = [str(root / m) for m in METHODS]
    assert main(["report", *runs, "--out", str(out), "--reps", "50"]) == 0
    return root, out


def test_records_are_checked_in():
    assert {"td3", "td3-amelpredsto"} <= set(METHODS)
    for method in METHODS:
        config = json.loads((GRID / method / "config.json").read_text())
        assert config["total_steps"] == 450_000 and config["preset"] == "paper"
        assert len(list((GRID / method / "eval").glob("step_*.npz"))) == 5


def test_every_figure_of_the_checked_in_report_is_regenerated(regenerated):
    _, out = regenerated
    want = {p.name for p in (GRID / "report" / "figures").glob("*.png")}
    got = {p.name for p in (out / "figures").glob("*.png")}
    assert want and want <= got
    text = (out / "report.md").read_text()
    for name in want:
        assert f"figures/{name}" in text
        with Image.open(out / "figures" / name) as im:
            assert im.size[0] > 100 and im.size[1] > 100


def test_regenerated_numbers_are_those_of_the_records(regenerated):
    """SR at the last checkpoint: the report's table against the eval npz's success
    flags averaged by hand (first over trials and targets per seed, then over seeds)."""
    root, out = regenerated
    text = (out / "report.md").read_text()
    for method in METHODS:
        with np.load(root / method / "eval" / "step_0450000.npz") as d:
            per_seed = d["success"].reshape(SEEDS, -1).mean(1)
        name = re.escape(Method.parse(method).name)
        row = re.search(rf"^\| {name} \| 450 000 \| ([0-9.]+) ± ([0-9.]+) \|", text, re.M)
        assert row, f"no metrics row for {method}"
        assert float(row.group(1)) == pytest.approx(100 * per_seed.mean(), abs=0.05)
        assert float(row.group(2)) == pytest.approx(100 * per_seed.std(), abs=0.05)
