"""A newcomer's bad inputs, one table: each is an exit status of 2 (or the documented
one), one line on stderr naming the fix, and nothing written or lost.

Every case runs against a copy of one tiny trained run (``finished``), through the
command line's ``main`` in this process (``sub``: a subprocess, where the process's
own exit matters); the copy's files are compared before and after.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_runs import lines

from jaxogn.cli import main as cli

ROOT = Path(__file__).resolve().parent.parent
TRAIN = ["train", "--repr", "none", "--preset", "smoke", "--no-progress"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("bad") / "run"
    assert cli.main(_tiny_train(out)) == 0
    return out


def _tiny_train(run: Path) -> list[str]:
    """A two-chunk train command line into ``run`` (the ``finished`` run's)."""
    return [
        *TRAIN,
        *("--seeds", "2", "--steps", "200", "--chunk-steps", "100"),
        *("--learning-starts", "100", "--buffer-size", "256", "--eval-chunks", "2"),
        *("--eval-trials", "1", "--out", str(run)),
    ]


def _read_only_folder(tmp_path: Path) -> Path:
    """A folder this process cannot create files in (root ignores permissions: then a
    system folder that refuses everyone), or skip."""
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    if not os.access(folder, os.W_OK):
        return folder
    for candidate in (Path("/sys"), Path("/proc")):
        try:
            (candidate / "jaxogn-probe").mkdir()
        except OSError:
            return candidate
        (candidate / "jaxogn-probe").rmdir()
    pytest.skip("no read-only folder on this machine")


def _snapshot(path: Path) -> dict[str, str]:
    """Every file under ``path`` -> its content hash."""
    return {
        str(f.relative_to(path)): hashlib.sha256(f.read_bytes()).hexdigest()
        for f in sorted(path.rglob("*"))
        if f.is_file()
    }


def _truncate(path: Path) -> None:
    os.truncate(path, path.stat().st_size // 2)


def _no_checkpoints(run):
    shutil.rmtree(run / "checkpoints")


def _truncated_metrics(run):
    _truncate(run / "metrics.jsonl")


def _truncated_checkpoint(run):
    data = run / "checkpoints" / "2" / "default" / "ocdbt.process_0" / "d"
    _truncate(max(data.iterdir(), key=lambda f: f.stat().st_size))


def _report_out_file(run):
    (run.parent / "report.txt").write_text("notes\n")


# (id, prepare(run), argv(run, tmp) -> list, exit status, words on the one stderr line,
# words its fix, after the last ';', must not name)
CASES = [
    ("resume-without-checkpoints", _no_checkpoints, lambda r, t: [*_tiny_train(r), "--resume"],
     2, ["holds no checkpoint", "--force"], []),
    ("resume-and-force", None, lambda r, t: [*_tiny_train(r), "--resume", "--force"],
     2, ["--resume", "--force"], []),
    ("resume-truncated-metrics", _truncated_metrics, lambda r, t: [*_tiny_train(r), "--resume"],
     2, ["metrics.jsonl:", "--force"], []),
    ("huge-seeds", None, lambda r, t: [*TRAIN, "--seeds", "1000000000", "--out", str(t / "new")],
     2, ["needs about", "--seeds"], []),
    ("huge-steps", None, lambda r, t: [*TRAIN, "--steps", "1000000000000000", "--out",
     str(t / "new")], 2, ["total_steps", "int32"], []),
    ("huge-buffer", None, lambda r, t: [*TRAIN, "--buffer-size", "3000000000", "--out",
     str(t / "new")], 2, ["buffer_capacity", "int32"], []),
    ("huge-seed", None, lambda r, t: [*TRAIN, "--seed", "5000000000", "--out", str(t / "new")],
     2, ["seed", "int32"], []),
    ("train-out-read-only", None, lambda r, t: [*TRAIN, "--out",
     str(_read_only_folder(t) / "run")], 2, ["cannot write", "--out"], []),
    ("export-out-read-only", None, lambda r, t: ["export", str(r), "--format", "npz", "--out",
     str(_read_only_folder(t) / "policy.npz")], 2, ["cannot write"], []),
    ("eval-out-read-only", None, lambda r, t: ["eval", str(r), "--out",
     str(_read_only_folder(t) / "eval.npz")], 2, ["cannot write"], []),
    ("report-out-a-file", _report_out_file, lambda r, t: ["report", str(r), "--out",
     str(r.parent / "report.txt")], 2, ["is a file"], ["Errno"]),
    ("truncated-checkpoint", _truncated_checkpoint, lambda r, t: ["eval", str(r)],
     2, ["checkpoints/2", "checkpoints/1"], ["checkpoints/2"]),
]  # fmt: skip


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize(("prepare", "argv", "code", "words", "absent"),
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])  # fmt: skip
def test_bad_input(finished, tmp_path, capsys, prepare, argv, code, words, absent):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    if prepare is not None:
        prepare(run)
    args = argv(run, tmp_path)
    before, around = _snapshot(run), sorted(p.name for p in tmp_path.iterdir())
    assert cli.main(args) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for word in words:
        assert word in err[0], err[0]
    for word in absent:
        assert word not in err[0].rsplit(";", 1)[-1], err[0]
    assert _snapshot(run) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == around


def test_resume_of_a_finished_run_compiles_nothing(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = _snapshot(run)
    assert cli.main([*_tiny_train(run), "--resume"]) == 0
    assert "already complete" in capsys.readouterr().out
    assert _snapshot(run) == before  # no compile record appended
    assert [r["kind"] for r in lines(run)].count("compile") == 1


def test_onnx_export_without_onnx_names_the_extra(finished, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "onnx", None)  # as if not installed
    start = time.monotonic()
    out = tmp_path / "policy.onnx"
    assert cli.main(["export", str(finished), "--format", "onnx", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'jaxogn[export]'" in err[0], err
    assert time.monotonic() - start < 5.0 and not out.exists()  # before loading the run


def _start(argv, cwd, **env):
    return subprocess.Popen(
        [sys.executable, "-m", "jaxogn.cli.main", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", **env},
    )


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_render_without_a_gl_library_prints_only_the_hint(finished, tmp_path):
    pytest.importorskip("mujoco")
    # probed in a process of its own: importing mujoco.osmesa binds PyOpenGL to OSMesa
    # (PYOPENGL_PLATFORM) for the rest of the process, which would leave later EGL
    # renders on this worker (test_render) without a backend
    probe = "import mujoco.osmesa as m; m.GLContext(4, 4).free()"
    if subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0:
        pytest.skip("OSMesa works here")
    npz = next((finished / "eval").iterdir())
    process = _start(["render", str(npz), "--out", "f.gif"], tmp_path, MUJOCO_GL="osmesa")
    _, err = process.communicate(timeout=120)
    assert process.returncode == 1  # documented: no GL backend
    assert len(err.strip().splitlines()) == 1 and "MUJOCO_GL" in err, err
    assert "Exception ignored" not in err and not (tmp_path / "f.gif").exists()


def test_a_repeated_sigint_answers_like_the_first(tmp_path):
    out = tmp_path / "run"
    process = _start([*TRAIN, "--out", str(out)], tmp_path)
    deadline = time.monotonic() + 240
    while not (out / "config.json").exists():
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.05)
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and time.monotonic() - sent < 5.0, err
    line = err.strip().splitlines()[-1]
    assert "Traceback" not in err and "resume with: jaxogn train" in line, err
