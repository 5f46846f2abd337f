"""``jaxogn train --log jsonl,csv,tensorboard,wandb``: the same scalars, per seed and as
seed means, per chunk and per evaluation, read back from each writer's own files (a
TensorBoard TFRecord file and a W&B offline run file parsed here, not by the writers)."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_runs import tiny_toml

from jaxogn.cli import main as cli
from jaxogn.experiment import tracking

ROOT = Path(__file__).resolve().parent.parent
#: The test extra installs wandb; without it only its part is skipped.
HAVE_WANDB = importlib.util.find_spec("wandb") is not None

TINY_TOML = tiny_toml((1, 2))


def test_scalars_tag_each_seed_and_the_seed_mean():
    record = {
        "kind": "eval",
        "chunk": 2,
        "step": 200,
        "sr": [0.25, 0.75],
        "return": [-1.0, -3.0],
        "sr_per_target": [[0.0, 0.5], [1.0, 0.5]],
    }
    assert tracking.scalars(record) == {
        "eval/sr/seed_0": 0.25,
        "eval/sr/seed_1": 0.75,
        "eval/sr/mean": 0.5,
        "eval/return/seed_0": -1.0,
        "eval/return/seed_1": -3.0,
        "eval/return/mean": -2.0,
    }
    chunk = {"kind": "chunk", "chunk": 1, "step": 100, "seconds": 2.0, "steps_per_s": 50.0}
    chunk.update(losses={"critic_loss": [1.0, 3.0]}, episodes=[4, 6])
    assert tracking.scalars(chunk) == {
        "train/critic_loss/seed_0": 1.0,
        "train/critic_loss/seed_1": 3.0,
        "train/critic_loss/mean": 2.0,
        "train/steps_per_s": 50.0,
        "train/episodes/seed_0": 4.0,
        "train/episodes/seed_1": 6.0,
        "train/episodes/mean": 5.0,
    }
    assert tracking.scalars({"kind": "compile", "chunk": 0, "seconds": 9.0}) == {}


def test_csv_rewinds_to_the_resumed_step(tmp_path):
    first = tracking.CsvWriter(tmp_path, {}, None)
    first.write(100, {"a": 1.0})
    first.write(200, {"a": 2.0})
    again = tracking.CsvWriter(tmp_path, {}, 100)
    again.write(200, {"a": 5.0})
    with open(tmp_path / "scalars.csv", newline="") as f:
        assert list(csv.reader(f)) == [
            ["step", "tag", "value"],
            ["100", "a", "1.0"],
            ["200", "a", "5.0"],
        ]


@pytest.mark.parametrize(
    ("log", "reason"),
    [
        ("csv,mlflow", "--log 'mlflow': choose from jsonl, csv, tensorboard, wandb"),
        ("wandb", "--log wandb needs the wandb package: pip install 'jaxogn[wandb]'"),
    ],
)
def test_bad_log_is_one_line_exit_2_before_training(capsys, monkeypatch, tmp_path, log, reason):
    real = tracking.importlib.util.find_spec
    monkeypatch.setattr(
        tracking.importlib.util, "find_spec", lambda n: None if n == "wandb" else real(n)
    )
    argv = ["train", "--preset", "smoke", "--log", log, "--out", str(tmp_path / "run")]
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip() == f"jaxogn train: error: {reason}"
    assert not (tmp_path / "run").exists()


@pytest.fixture(scope="module")
def tracked_run(tmp_path_factory):
    """A tiny run (2 chunks, an evaluation after each) logged to every writer."""
    root = tmp_path_factory.mktemp("tracked")
    (root / "tiny.toml").write_text(TINY_TOML)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WANDB_MODE": "offline", "WANDB_SILENT": "true"}
    writers = "jsonl,csv,tensorboard" + (",wandb" if HAVE_WANDB else "")
    argv = ["train", "--config", "tiny.toml", "--out", "run", "--no-progress", "--log", writers]
    done = subprocess.run(
        [sys.executable, "-m", "jaxogn.cli.main", *argv],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return root / "run"


def expected(run: Path) -> dict[tuple[int, str], float]:
    """(step, tag) -> value from metrics.jsonl, computed here from its per-seed lists."""
    out = {}
    for line in (run / "metrics.jsonl").read_text().splitlines():
        r = json.loads(line)
        if r["kind"] == "chunk":
            per_seed = {**r["losses"], "episode_return": r["episode_return"]}
            prefix = "train"
        elif r["kind"] == "eval":
            per_seed = {k: r[k] for k in ("sr", "spl", "dts", "return")}
            prefix = "eval"
        else:
            continue
        for name, values in per_seed.items():
            for i, v in enumerate(values):
                out[r["step"], f"{prefix}/{name}/seed_{i}"] = v
            out[r["step"], f"{prefix}/{name}/mean"] = float(np.mean(values))
    return out


def assert_contains(found: dict, want: dict) -> None:
    missing = sorted(set(want) - set(found))
    assert not missing, missing[:5]
    for key, value in want.items():
        assert found[key] == pytest.approx(value, rel=1e-6, abs=1e-6), key


def test_csv_holds_the_scalars(tracked_run):
    with open(tracked_run / "scalars.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert_contains(
        {(int(r["step"]), r["tag"]): float(r["value"]) for r in rows}, expected(tracked_run)
    )


def read_tfrecords(path: Path) -> list[bytes]:
    """The payloads of a TFRecord file: u64 length, u32 CRC, data, u32 CRC each."""
    data, out, pos = path.read_bytes(), [], 0
    while pos < len(data):
        (length,) = struct.unpack("<Q", data[pos : pos + 8])
        out.append(data[pos + 12 : pos + 12 + length])
        pos += 12 + length + 4
    return out


def test_tensorboard_event_files_hold_the_scalars(tracked_run):
    from tensorboardX.proto.event_pb2 import Event

    (events,) = (tracked_run / "tensorboard").glob("events.out.tfevents.*")
    found = {}
    for payload in read_tfrecords(events):
        event = Event.FromString(payload)
        for value in event.summary.value:
            if value.HasField("simple_value"):
                found[event.step, value.tag] = value.simple_value
    assert_contains(found, {k: np.float32(v) for k, v in expected(tracked_run).items()})


def read_wandb_records(path: Path) -> list[bytes]:
    """The records of a W&B run file: a 7-byte header (':W&B', magic, version), then
    LevelDB log records (u32 CRC, u16 length, u8 type) in 32 KiB blocks."""
    data, block = path.read_bytes(), 32768
    assert data[:4] == b":W&B"
    out, parts, pos = [], [], 7
    while pos + 7 <= len(data):
        left = block - pos % block
        crc, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        if left < 7 or (length == 0 and kind == 0):
            pos += left
            continue
        parts.append(data[pos + 7 : pos + 7 + length])
        pos += 7 + length
        if kind in (1, 4):  # a full record, or the last part of one
            out.append(b"".join(parts))
            parts = []
    return out


@pytest.mark.skipif(not HAVE_WANDB, reason="wandb is not installed (pip install '.[test]')")
def test_wandb_offline_run_holds_the_scalars_and_config(tracked_run):
    from wandb.proto.wandb_internal_pb2 import Record

    (run_file,) = (tracked_run / "wandb").glob("offline-run-*/run-*.wandb")
    found, config = {}, {}
    for payload in read_wandb_records(run_file):
        record = Record.FromString(payload)
        if record.WhichOneof("record_type") == "history":
            step = record.history.step.num
            for item in record.history.item:
                tag = item.key or "/".join(item.nested_key)
                found[step, tag] = json.loads(item.value_json)
        elif record.WhichOneof("record_type") == "run":
            config = {u.key: json.loads(u.value_json) for u in record.run.config.update}
    assert_contains(found, expected(tracked_run))
    saved = json.loads((tracked_run / "config.json").read_text())
    assert config["agent"] == saved["agent"] and config["total_steps"] == 200


def _csv_rows(path: Path) -> list[tuple[int, str, float]]:
    with open(path, newline="") as f:
        return [(int(r["step"]), r["tag"], float(r["value"])) for r in csv.DictReader(f)]


def test_sweep_points_go_to_their_own_directories_and_resume_rewinds(tmp_path):
    def records(label, start_chunk, chunks):
        yield {"kind": "compile", "chunk": start_chunk, "sweep": label, "seconds": 1.0}
        for c in chunks:
            yield {"kind": "chunk", "chunk": c, "step": 100 * c, "sweep": label, "q": [c, c]}

    first = tracking.Tracking(tmp_path, ("csv",), {}, chunk_steps=100)
    for label in ("lr=0.1", "lr=0.2"):
        for record in records(label, 0, (1, 2)):
            first(record)
    first.close()
    rows = _csv_rows(tmp_path / "lr=0.2" / "scalars.csv")
    assert [(s, t) for s, t, _ in rows if t == "train/q/mean"] == [
        (100, "train/q/mean"),
        (200, "train/q/mean"),
    ]
    resumed = tracking.Tracking(tmp_path, ("csv",), {}, chunk_steps=100)
    for record in records("lr=0.1", 1, (2,)):  # resumed from chunk 1's checkpoint
        resumed(record | {"q": [7.0, 7.0]} if record["kind"] == "chunk" else record)
    resumed.close()
    means = [
        (s, v) for s, t, v in _csv_rows(tmp_path / "lr=0.1" / "scalars.csv") if t == "train/q/mean"
    ]
    assert means == [(100, 1.0), (200, 7.0)]
