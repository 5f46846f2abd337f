"""What a newcomer meets at the command line: help texts, bad files (exit 2, one line),
and Ctrl-C during ``jaxogn train`` (exit 130, one line, resumable)."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from jaxogn.cli import cost, grid, render, report
from jaxogn.cli import main as cli
from jaxogn.config import PRESET_HELP
from jaxogn.experiment import runner

ROOT = Path(__file__).resolve().parent.parent


# ---- help texts ----------------------------------------------------------------------------
def _parsers() -> dict[str, argparse.ArgumentParser]:
    top = cli.build_parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    parsers = {"jaxogn": top, **{f"jaxogn {n}": p for n, p in sub.choices.items()}}
    for name, module in (("cost", cost), ("grid", grid), ("report", report), ("render", render)):
        parsers[f"jaxogn {name}"] = module.build_parser()
    parsers["jaxogn bench"] = cli._delegated_main("bench").func.__globals__["build_parser"](
        "jaxogn bench"
    )
    return parsers


@pytest.mark.parametrize("name", list(_parsers()))
def test_every_flag_has_help_with_its_default(name):
    parser = _parsers()[name]
    assert "``" not in (parser.description or ""), parser.description
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
            continue
        assert action.help, f"{name} {action.dest}: no help"
        assert "``" not in action.help
        takes_value = action.nargs != 0 and action.option_strings and not action.required
        if takes_value:
            assert "default" in action.help, f"{name} {action.option_strings}: {action.help}"


def test_preset_help_says_what_each_preset_is():
    text = _parsers()["jaxogn train"].format_help()
    flat = " ".join(text.split())
    for preset, what in PRESET_HELP.items():
        assert f"{preset}: {' '.join(what.split())}" in flat


def test_descriptions_are_sentences_and_bench_names_itself():
    parsers = _parsers()
    for name in ("jaxogn", "jaxogn cost", "jaxogn train", "jaxogn eval", "jaxogn bench"):
        description = parsers[name].description
        assert description[0].isupper() and description.endswith("."), (name, description)
    assert parsers["jaxogn bench"].format_usage().startswith("usage: jaxogn bench")
    assert "jaxogn bench" in parsers["jaxogn"].format_help()


# ---- bad files: exit 2, one line naming the file and the fix --------------------------------
@pytest.fixture(scope="module")
def finished_run(tiny_run_dir):
    return tiny_run_dir("td3", "none")[0]  # read-only: the tests below change copies


def _copy(run: Path, tmp_path: Path) -> Path:
    shutil.copytree(run, tmp_path / "run")
    return tmp_path / "run"


def _one_line_exit_2(capsys, argv, *names):
    main = render.main if argv[0] == "render" else cli.main
    code = main(argv[1:] if argv[0] == "render" else argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    for name in names:
        assert str(name) in err[0], err
    assert "Traceback" not in err[0]
    return err[0]


def _truncate(path: Path) -> None:
    os.truncate(path, path.stat().st_size // 2)


@pytest.mark.parametrize("command", ["eval", "train"])
def test_corrupt_config_json(finished_run, tmp_path, capsys, command):
    run = _copy(finished_run, tmp_path)
    _truncate(run / "config.json")
    argv = ["eval", str(run)]
    if command == "train":
        argv = ["train", "--repr", "none", "--preset", "smoke", "--out", str(run), "--resume"]
    line = _one_line_exit_2(capsys, argv, run / "config.json")
    assert "--force" in line


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("part", ["data", "_METADATA"])
def test_truncated_checkpoint(finished_run, tmp_path, capsys, part):
    run = _copy(finished_run, tmp_path)
    default = run / "checkpoints" / "2" / "default"
    if part == "data":
        target = max((default / "ocdbt.process_0" / "d").iterdir(), key=lambda f: f.stat().st_size)
    else:
        target = default / "_METADATA"
    _truncate(target)
    line = _one_line_exit_2(capsys, ["eval", str(run)], run / "checkpoints" / "2")
    assert "checkpoints/1" in line  # the fix: the other checkpoint


def test_eval_of_a_checkpoint_that_is_not_a_number(finished_run, capsys):
    path = finished_run / "checkpoints" / "abc"
    line = _one_line_exit_2(capsys, ["eval", str(path)], path)
    assert "checkpoints/N" in line and "2" in line


def test_train_out_naming_a_file(tmp_path, capsys):
    path = tmp_path / "notes.txt"
    path.write_text("not a run\n")
    _one_line_exit_2(capsys, ["train", "--preset", "smoke", "--out", str(path)], path, "--out")
    assert path.read_text() == "not a run\n"


@pytest.mark.parametrize("kind", ["truncated", "text"])
def test_render_of_a_bad_npz(finished_run, tmp_path, capsys, kind):
    path = tmp_path / "flight.npz"
    if kind == "truncated":
        shutil.copy(finished_run / "eval" / "step_0000200.npz", path)
        _truncate(path)
    else:
        path.write_text("seed,target,return\n0,0,1.0\n")
    line = _one_line_exit_2(capsys, ["render", str(path)], path, "jaxogn eval")
    assert "pickle" not in line


# ---- Ctrl-C ------------------------------------------------------------------------------
#: The smoke preset, not TINY: the command line cannot set TINY's two-target task, and
#: 12 chunks of 500 steps keep the run going long enough for SIGINT to land mid-run.
SMOKE_ARGV = ["train", "--repr", "none", "--preset", "smoke", "--steps", "6000"]


def _start(argv, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    return subprocess.Popen(
        [sys.executable, "-m", "jaxogn.cli.main", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )


def _interrupt(process, ready, timeout=240.0):
    """SIGINT once ``ready()``; (exit status, seconds to exit, stderr)."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    return process.returncode, time.monotonic() - sent, err


def _chunks(out: Path) -> list[int]:
    if not (out / "metrics.jsonl").exists():
        return []
    lines = (out / "metrics.jsonl").read_text().splitlines()
    return [r["chunk"] for r in map(json.loads, lines) if r["kind"] == "chunk"]


def test_ctrl_c_keeps_finished_chunks_and_says_how_to_resume(tmp_path, capsys):
    out = tmp_path / "run"
    process = _start([*SMOKE_ARGV, "--out", str(out)], tmp_path)
    code, seconds, err = _interrupt(process, lambda: len(_chunks(out)) >= 2)
    assert code == 130 and seconds < 5.0, (code, seconds, err)
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith("jaxogn train: interrupted: kept chunks 1-"), line
    kept = int(line.split("kept chunks 1-")[1].split()[0])
    assert kept >= 1  # chunk 2's record came before its evaluation and checkpoint
    assert runner.Checkpoints(out / "checkpoints").latest() == kept
    command = line.split("resume with: ")[1]
    argv = shlex.split(command)
    assert argv[:1] == ["jaxogn"] and argv[-1] == "--resume"

    assert cli.main(argv[1:] + ["--no-progress"]) == 0
    assert _chunks(out) == list(range(1, 13))  # every chunk exactly once after the resume
    evals = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["chunk"] for r in evals if r["kind"] == "eval"] == [2, 4]
    assert capsys.readouterr().out.strip().endswith(f"run directory: {out}")


def test_ctrl_c_during_compilation_answers_at_once(tmp_path):
    out = tmp_path / "run"
    process = _start([*SMOKE_ARGV, "--out", str(out)], tmp_path)
    code, seconds, err = _interrupt(process, lambda: (out / "config.json").exists())
    assert code == 130 and seconds < 5.0, (code, seconds, err)
    line = err.strip().splitlines()[-1]
    assert "no checkpoint yet" in line and line.endswith("--resume"), line
    assert _chunks(out) == []


# ---- jaxogn bench: the checkout's benchmarks/, loaded from its folder -------------------------
@pytest.fixture
def benchmarks_modules():
    """The ``benchmarks`` modules imported so far, put back after the test."""
    saved = {n: m for n, m in sys.modules.items() if n.split(".")[0] == "benchmarks"}
    yield
    for name in [n for n in sys.modules if n.split(".")[0] == "benchmarks"]:
        del sys.modules[name]
    sys.modules.update(saved)


def test_bench_loads_the_checkouts_benchmarks_without_touching_sys_path(
    tmp_path, monkeypatch, capsys, benchmarks_modules
):
    folder = tmp_path / "benchmarks"
    folder.mkdir()
    (folder / "__init__.py").write_text("")
    (folder / "helper.py").write_text("VALUE = 7\n")
    (folder / "__main__.py").write_text(
        "from benchmarks.helper import VALUE\n\n\ndef main(argv, prog=None):\n"
        "    print(prog, VALUE, argv)\n    return 0\n"
    )
    monkeypatch.chdir(tmp_path)
    path = list(sys.path)
    assert cli.main(["bench", "--quick"]) == 0
    assert capsys.readouterr().out == "jaxogn bench 7 ['--quick']\n"
    assert sys.path == path
    assert Path(sys.modules["benchmarks"].__file__).parent == folder


def test_bench_outside_a_checkout_says_so_in_one_line(
    tmp_path, monkeypatch, capsys, benchmarks_modules
):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli, "package_parent", lambda: tmp_path / "site")
    assert cli.main(["bench", "--quick"]) == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "not in the wheel" in err and "pip install -e ." in err
