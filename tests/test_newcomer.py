"""What a newcomer is told, without training: where compiled programs are cached, the
Ctrl-C line after a partial checkpoint, the CPU estimate before compiling, render's
outputs and the memory estimate's units."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from jaxogn.analysis import render
from jaxogn.cli import compile_cache
from jaxogn.cli.main import interrupted_line
from jaxogn.config import make_config
from jaxogn.experiment.memory import format_bytes
from jaxogn.experiment.progress import table_line


@pytest.mark.parametrize(
    ("environ", "want"),
    [
        ({}, Path.home() / ".cache" / "jaxogn" / "jax"),
        ({"XDG_CACHE_HOME": "/xdg"}, Path("/xdg/jaxogn/jax")),
        ({"JAXOGN_CACHE_DIR": "/elsewhere"}, Path("/elsewhere")),
        ({"JAXOGN_CACHE_DIR": "off"}, None),
        ({"JAXOGN_CACHE_DIR": "OFF", "XDG_CACHE_HOME": "/xdg"}, None),
    ],
)
def test_cache_folder(environ, want):
    assert compile_cache.cache_dir(environ) == want


def test_a_users_jax_cache_variable_is_kept(monkeypatch, tmp_path):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setenv("JAXOGN_CACHE_DIR", str(tmp_path / "ours"))
    assert compile_cache.configure(["train"]) == str(tmp_path / "mine")
    assert not (tmp_path / "ours").exists()


@pytest.mark.parametrize("argv", [["train", compile_cache.FLAG], ["bench", "--quick"]])
def test_no_compile_cache_flag_and_bench(monkeypatch, tmp_path, argv):
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("JAXOGN_CACHE_DIR", str(tmp_path / "ours"))
    assert compile_cache.configure(argv) is None
    assert not (tmp_path / "ours").exists()


@pytest.mark.parametrize(
    ("saved", "chunk", "partial", "kept", "lost"),
    [
        (3, 4, 50, "kept chunks 1-3 and 50 steps of chunk 4 of 10 (step 350)", "lost the rest of"),
        (None, 1, 50, "kept 50 steps of chunk 1 of 10 (step 50)", "lost the rest of the unfin"),
        (3, 4, 0, "kept chunks 1-3 of 10 (step 300)", "lost the unfinished chunk 4"),
        (None, 1, 0, "no checkpoint yet", "lost the unfinished chunk 1"),
    ],
)
def test_interrupted_line_counts_a_partial_checkpoint(saved, chunk, partial, kept, lost):
    e = SimpleNamespace(saved=saved, chunk=chunk, chunks=10, partial=partial)
    line = interrupted_line(e, Path("runs/x"), 100, ["train", "--preset", "smoke"])
    assert kept in line and lost in line and line.endswith("--out runs/x --resume"), line


def test_cpu_estimate_before_compiling():
    paper = make_config("td3", "amelpred-sto", "paper")
    line = table_line(paper, "cpu")
    assert "9.8 h" in line and "--preset smoke" in line
    assert table_line(paper, "gpu") is None
    assert table_line(make_config("td3", "none", "smoke"), "cpu") is None


def test_render_outputs(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"PNG frames go into a directory.*--out .*frames"):
        render.output_kind(tmp_path / "frames.png")
    assert render.output_kind(tmp_path / "frames") == "png"
    monkeypatch.setattr(render, "ffmpeg", lambda: None)
    with pytest.raises(ValueError, match=r"pip install 'jaxogn\[render\]'"):
        render.output_kind(tmp_path / "a.mp4")


def test_byte_units():
    assert [format_bytes(n) for n in (512, 3.2e6, 1.5e9, 1.01e15)] == [
        "512 B",
        "3.2 MB",
        "1.5 GB",
        "1010 TB",
    ]
