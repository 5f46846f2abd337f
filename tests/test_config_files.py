"""Configs from files and the command line: ``jaxogn train --config FILE``, ``--set
section.field=value`` and ``--print-config``, layered preset -> file -> flags -> --set."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_runs import tiny_toml

from jaxogn.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent

TINY_TOML = tiny_toml((2,), agent="gamma = 0.97")


def _printed(capsys, argv) -> dict:
    """The config that ``jaxogn train ARGV --print-config`` prints (exit 0 asserted)."""
    assert cli.main(["train", *argv, "--print-config"]) == 0
    return json.loads(capsys.readouterr().out)


def _error(capsys, argv) -> str:
    """The one error line of ``jaxogn train ARGV --print-config`` (exit 2 asserted)."""
    assert cli.main(["train", *argv, "--print-config"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.fixture
def toml_file(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_TOML)
    return path


def test_layers_apply_in_order_preset_file_flags_set(capsys, toml_file):
    config = _printed(capsys, ["--config", str(toml_file)])
    assert config["agent"]["gamma"] == 0.97 and config["num_seeds"] == 2
    assert config["agent"]["batch_size"] == 32  # the smoke preset's, which the file keeps
    assert config["agent"]["hidden"] == [32, 32]
    assert config["task"]["episode_time"] == 3.0
    flagged = _printed(capsys, ["--config", str(toml_file), "--seeds", "4", "--task", "wind"])
    assert flagged["num_seeds"] == 4
    assert flagged["task"]["wind"] == {} and flagged["task"]["episode_time"] == 3.0
    last = _printed(capsys, ["--config", str(toml_file), "--seeds", "4", "--set", "num_seeds=5"])
    assert last["num_seeds"] == 5


def test_set_reaches_every_section_with_typed_literals(capsys):
    config = _printed(
        capsys,
        [
            "--preset",
            "smoke",
            "--set",
            "agent.gamma=0.9",
            "--set",
            "repr.coef=0.25",
            "--set",
            "agent.hidden=[256,256]",
            "--set",
            "agent.max_grad_norm=1",
            "--set",
            "task.episode_time=5",
            "--set",
            "observation=tc",
            "--set",
            "repr.target_sample=false",
        ],
    )
    assert config["agent"]["gamma"] == 0.9 and config["repr"]["coef"] == 0.25
    assert config["agent"]["hidden"] == [256, 256] and config["agent"]["max_grad_norm"] == 1.0
    assert config["task"] == {"episode_time": 5}
    assert config["observation"] == "tc" and config["repr"]["target_sample"] is False


def test_set_algo_takes_that_algorithms_defaults(capsys):
    config = _printed(capsys, ["--preset", "smoke", "--set", "agent.algo=dqn", "--repr", "none"])
    assert config["agent"]["algo"] == "dqn"
    assert config["agent"]["train_freq"] == 4  # SB3's DQN default, not TD3's 1
    assert config["agent"]["target_update_interval"] == 200  # smoke preset for DQN


@pytest.mark.parametrize(
    ("setting", "reason"),
    [
        ("agent.gama=0.9", "unknown config field agent.gama"),
        ("nofield=1", "unknown config field nofield"),
        ("num_seeds=2.5", "num_seeds must be an integer, got 2.5"),
        ("agent.gamma=yes", "agent.gamma must be a number, got 'yes'"),
        ("agent.hidden=[1.5]", "agent.hidden must be a list of int"),
        ("repr=3", "repr must be a table of fields"),
        ("agent.gamma=1.5", "gamma must be in (0, 1]"),
        ("task.nofield=1", "unknown task field"),
        ("gamma", "expected section.field=value"),
    ],
)
def test_bad_set_is_one_line_exit_2(capsys, setting, reason):
    assert reason in _error(capsys, ["--preset", "smoke", "--set", setting])


def test_bad_files_are_one_line_exit_2(capsys, tmp_path):
    assert "No such file" in _error(capsys, ["--config", str(tmp_path / "missing.toml")])
    (tmp_path / "bad.toml").write_text("num_seeds = \n")
    assert "bad.toml" in _error(capsys, ["--config", str(tmp_path / "bad.toml")])
    (tmp_path / "x.ini").write_text("")
    assert "use .toml, .yaml" in _error(capsys, ["--config", str(tmp_path / "x.ini")])
    (tmp_path / "list.json").write_text("[1, 2]")
    assert "expected a table" in _error(capsys, ["--config", str(tmp_path / "list.json")])


def test_yaml_file_equals_toml_file_and_needs_pyyaml(capsys, tmp_path, toml_file, monkeypatch):
    import tomllib

    import yaml

    (tmp_path / "tiny.yaml").write_text(yaml.safe_dump(tomllib.loads(TINY_TOML)))
    from_yaml = _printed(capsys, ["--config", str(tmp_path / "tiny.yaml")])
    assert from_yaml == _printed(capsys, ["--config", str(toml_file)])
    monkeypatch.setitem(sys.modules, "yaml", None)
    assert "pip install 'jaxogn[yaml]'" in _error(capsys, ["--config", str(tmp_path / "tiny.yaml")])


def _train(argv, cwd) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "jaxogn.cli.main", "train", *argv, "--no-progress"],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_file_and_set_round_trip_into_the_runs_config_json(capsys, tmp_path, toml_file):
    out = tmp_path / "run"
    done = _train(
        ["--config", str(toml_file), "--set", "repr.coef=0.5", "--out", str(out)], tmp_path
    )
    assert done.returncode == 0, done.stderr[-2000:]
    saved = json.loads((out / "config.json").read_text())
    assert saved["agent"]["gamma"] == 0.97 and saved["repr"]["coef"] == 0.5
    assert saved["total_steps"] == 200 and saved["eval_chunks"] == [2]
    assert saved["task"]["targets"] == [[0.6, 0.0, 1.0], [-0.9, 0.0, 1.0]]
    assert saved["method"] == "TD3"
    evals = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in evals if r["kind"] == "eval"] == [200]
    again = _printed(capsys, ["--config", str(out / "config.json")])
    recorded = {k: v for k, v in saved.items() if k not in ("method", "jaxogn_version")}
    assert again == recorded


def _every_field():
    """(dotted name, value) of every field of the default config, sections included."""
    from jaxogn.config import make_config

    config = make_config().to_dict()
    for name, value in config.items():
        if isinstance(value, dict) and name != "task":
            yield from ((f"{name}.{k}", v) for k, v in value.items())
        else:
            yield name, value


def test_set_reaches_every_field_of_the_config():
    """Each field set to its own value (as JSON) resolves to the same config, so no
    field is out of --set's reach."""
    from jaxogn.config import make_config
    from jaxogn.config_files import parse_set, resolve

    fields = list(_every_field())
    assert len(fields) > 40
    items = [f"{name}={json.dumps(value)}" for name, value in fields]
    assert resolve([parse_set(items)]) == make_config()


def test_yaml_reads_exponent_floats(capsys, tmp_path):
    (tmp_path / "lr.yaml").write_text("preset: smoke\nagent:\n  lr: 1e-3\nrepr:\n  lr: 5E-4\n")
    config = _printed(capsys, ["--config", str(tmp_path / "lr.yaml")])
    assert config["agent"]["lr"] == 0.001 and config["repr"]["lr"] == 0.0005
