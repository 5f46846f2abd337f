"""Helpers shared by the benchmark scripts: machine/version/commit info, timing of jitted
functions (compile time apart, warm-up, median of repeats), markdown tables and JSON
output: every script prints a table and writes JSON with the machine (device, jax
version, commit), its configuration and the numbers, so that runs on different machines
can be set side by side."""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import statistics
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import jax


def git_commit() -> str:
    """``HEAD``'s hash, with ``-dirty`` when tracked files have changes ("unknown" outside git)."""
    here = Path(__file__).resolve().parent
    try:
        run = lambda *cmd: subprocess.run(
            cmd, cwd=here, capture_output=True, text=True, check=True
        ).stdout.strip()
        commit = run("git", "rev-parse", "HEAD")
        dirty = run("git", "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def machine_info() -> dict[str, Any]:
    """Device, library versions, host and commit, for comparing results across machines."""
    device = jax.devices()[0]
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {
        "date_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "commit": git_commit(),
        "platform": device.platform,
        "device": device.device_kind,
        "device_count": jax.device_count(),
        "cpu": cpu,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "compilation_cache": jax.config.jax_compilation_cache_dir,
    }


@dataclass(frozen=True)
class Timing:
    """Wall times of one benchmarked function, s."""

    compile_s: float
    median_s: float
    min_s: float
    times_s: tuple[float, ...]


def time_jitted(fn: Callable, *args, repeats: int = 3, warmup: int = 1) -> tuple[Timing, Any]:
    """Compile ``jax.jit(fn)`` for ``args`` (timed apart), run it ``warmup`` times, then
    ``repeats`` timed calls, each ended by ``jax.block_until_ready``.

    Returns:
        (the timing, the output of the last call).
    """
    compiled, compile_s = compile_aot(jax.jit(fn), *args)
    timing, out = time_calls(compiled, *args, repeats=repeats, warmup=warmup)
    return Timing(compile_s, timing.median_s, timing.min_s, timing.times_s), out


def time_calls(compiled: Callable, *args, repeats: int = 3, warmup: int = 1) -> tuple[Timing, Any]:
    """``warmup`` untimed calls of an already compiled ``compiled(*args)``, then
    ``repeats`` timed ones, each ended by ``jax.block_until_ready`` (``compile_s`` = 0).

    Returns:
        (the timing, the output of the last call).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError(f"need repeats >= 1 and warmup >= 0, got {repeats}, {warmup}")
    out = None
    for _ in range(warmup):
        out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - start)
    return Timing(0.0, statistics.median(times), min(times), tuple(times)), out


def compile_aot(jitted: Callable, *args) -> tuple[Any, float]:
    """``jitted.lower(*args).compile()`` and its wall time, s."""
    start = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return compiled, time.perf_counter() - start


def time_threaded(
    compiled: Callable, state, repeats: int, warmup: int = 1
) -> tuple[Timing, Any, list]:
    """Time ``state, out = compiled(state)`` calls that consume their input (donated
    buffers): ``warmup`` untimed calls, then ``repeats`` timed ones, each ended by
    ``jax.block_until_ready``. ``compile_s`` of the result is 0 (compile apart).

    Returns:
        (the timing, the last state, the outputs of the timed calls on the host).
    """
    if repeats < 1 or warmup < 0:
        raise ValueError(f"need repeats >= 1 and warmup >= 0, got {repeats}, {warmup}")
    for _ in range(warmup):
        state, _ = jax.block_until_ready(compiled(state))
    times, outs = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        state, out = jax.block_until_ready(compiled(state))
        times.append(time.perf_counter() - start)
        outs.append(jax.device_get(out))
    return Timing(0.0, statistics.median(times), min(times), tuple(times)), state, outs


@dataclass
class Budget:
    """A wall-clock allowance (``time.perf_counter`` deadline, s) for adaptive runs, and
    the benchmark points it turned away (``skipped``, one line each)."""

    deadline: float = math.inf
    skipped: list[str] = field(default_factory=list)

    @staticmethod
    def of(seconds: float | None) -> Budget:
        """A budget of ``seconds`` from now (None: unlimited)."""
        return Budget() if seconds is None else Budget(time.perf_counter() + seconds)

    def left(self) -> float:
        """Seconds left (negative once past the deadline)."""
        return self.deadline - time.perf_counter()

    def share(self, seconds: float) -> Budget:
        """A sub-budget of at most ``seconds`` from now, within this one's deadline."""
        return Budget(min(self.deadline, time.perf_counter() + seconds))

    def allows(self, what: str, predicted_s: float) -> bool:
        """Whether ``what``, predicted to take ``predicted_s`` s, fits in what is left;
        records the skip when it does not."""
        left = self.left()
        if predicted_s <= left:
            return True
        self.skipped.append(
            f"{what}: skipped, predicted {predicted_s:.0f} s > {max(left, 0.0):.0f} s left"
        )
        return False


def markdown_table(rows: Sequence[dict], columns: Sequence[tuple[str, str, str]]) -> str:
    """A markdown table of ``rows`` with ``columns`` = (key, header, format spec)."""
    lines = [
        "| " + " | ".join(header for _, header, _ in columns) + " |",
        "|" + "|".join("---:" for _ in columns) + "|",
    ]
    for row in rows:
        cells = [format(row[key], spec) if key in row else "" for key, _, spec in columns]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def with_notes(tables: Sequence[str], notes: Sequence[str]) -> str:
    """Markdown ``tables`` (empty ones dropped), then ``notes`` as a bullet list."""
    bullets = "\n".join(f"- {note}" for note in notes)
    return "\n\n".join([t for t in tables if t] + ([bullets] if bullets else []))


def results_table(payload: dict, columns) -> str:
    """The markdown table of a payload's ``results`` rows, with its ``notes``."""
    rows = payload["results"]
    return with_notes([markdown_table(rows, columns) if rows else ""], payload["notes"])


def write_json(path: str | os.PathLike | None, payload: dict) -> None:
    """Write ``payload`` (plus nothing else) as indented JSON, creating parent dirs."""
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, default=_jsonable) + "\n")


def _jsonable(value):
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Timing):
        return asdict(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def int_list(text: str) -> list[int]:
    """Parse "1,1024,16K,1M" into ints (K = 1 024, M = 1 048 576)."""
    scale = {"K": 1024, "M": 1024 * 1024}
    out = []
    for part in text.split(","):
        part = part.strip().upper()
        factor = scale.get(part[-1:], 1)
        number = part[:-1] if factor > 1 else part
        if not number.isdigit() or int(number) < 1:
            raise argparse.ArgumentTypeError(
                f"expected positive integers like 1,1K,16K, got {text!r}"
            )
        out.append(int(number) * factor)
    return out


def str_list(text: str) -> list[str]:
    """Parse "a,b" into ["a", "b"]."""
    return [part.strip() for part in text.split(",") if part.strip()]


def base_parser(description: str) -> argparse.ArgumentParser:
    """Arguments every benchmark takes: ``--repeats``, ``--out`` and ``--quick``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--repeats", type=int, default=3, help="timed repeats (median kept)")
    parser.add_argument("--out", default=None, help="write the results as JSON to this path")
    parser.add_argument(
        "--quick", action="store_true", help="tiny configuration that runs in seconds"
    )
    return parser
