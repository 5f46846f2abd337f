"""Run directories: config, metrics log, evaluation arrays and orbax checkpoints.

Layout::

    RUN/config.json          resolved TrainConfig (+ method, jaxogn version)
    RUN/metrics.jsonl        one JSON line per chunk and per evaluation
    RUN/eval/step_<N>.npz    per-episode arrays at env step N (per seed)
    RUN/checkpoints/<chunk>/ orbax checkpoints of the whole TrainState
    RUN/checkpoints-partial/<iteration>/  the latest time-based checkpoint inside a
                             chunk (``jaxogn.experiment.midchunk``)

A sweep (``jaxogn.training.sweep``) is a directory of run directories, one per point::

    OUT/sweep.json           base config, the sweep and its points' labels
    OUT/<label>/             a run directory without checkpoints (e.g. OUT/lr=0.0003/)
    OUT/checkpoints/<chunk>/ orbax checkpoints of the shared TrainState (every point)
    OUT/sweep.md, sweep.csv  the points side by side

A directory is never silently overwritten: opening an existing one needs
``resume=True`` (continue from its last checkpoint, with the same config) or
``force=True`` (delete it first). Only the writer (process 0 of a multi-host job)
writes; every process checks, and all wait for each other around the writes.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from jaxogn.config import TrainConfig
from jaxogn.training import distributed
from jaxogn.training.sweep import normalised

SWEEP_FILE = "sweep.json"


class RunDirError(ValueError):
    """A run directory clash or mismatch, with a one-line reason."""


def eval_name(step: int) -> str:
    return f"step_{step:07d}.npz"


def read_config(path: Path) -> TrainConfig:
    """The TrainConfig of a config.json (extra keys such as 'method' ignored);
    ``RunDirError`` when it is not one."""
    try:
        saved = json.loads(Path(path).read_text())
        fields = {k: v for k, v in saved.items() if k in TrainConfig().to_dict()}
        return TrainConfig.from_dict(fields)
    except (ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError) as e:
        reason = " ".join(str(e).split()) or type(e).__name__
        raise RunDirError(
            f"{path}: not a valid config.json ({reason}); restore it, or start the run "
            "again with --force"
        ) from None


@contextlib.contextmanager
def writing(path: Path):
    """An ``OSError`` while creating ``path`` (read-only folder, full disk) as a
    ``RunDirError`` with a one-line reason."""
    try:
        yield
    except OSError as e:
        reason = e.strerror or type(e).__name__
        raise RunDirError(f"cannot write {path} ({reason}); choose another --out") from None


def _claim(path: Path, resume: bool, force: bool, writer: bool, mismatch: Callable) -> bool:
    """Check (every process) and clear (the writer, on ``force``) a directory about to
    hold a run or sweep; ``mismatch()`` -> reason why a resume does not fit, or None.
    Returns whether an existing directory is resumed."""
    if resume and force:
        raise RunDirError("--resume continues a run and --force deletes it first: pass one of them")
    if path.exists() and not path.is_dir():
        raise RunDirError(f"{path} is a file, not a run directory; choose another --out")
    exists = any((path / f).exists() for f in ("config.json", "metrics.jsonl", SWEEP_FILE))
    if exists and resume:
        reason = mismatch()
        if reason:
            raise RunDirError(f"{path}: {reason}")
    elif exists and not force:
        raise RunDirError(
            f"{path} already holds a run; pass --resume to continue it or --force to overwrite it"
        )
    elif resume and not exists:
        raise RunDirError(f"{path}: nothing to resume (no config.json)")
    distributed.barrier("jaxogn-rundir-checked")
    if exists and force and not resume and writer:
        with writing(path):
            shutil.rmtree(path)
    return exists and resume


class RunDir:
    """A run directory opened for writing (see module docstring).

    ``label`` names a sweep point: its method becomes e.g. 'TD3 lr=0.0003' (distinct
    names for ``jaxogn report``) and config.json records it under 'sweep'.
    """

    def __init__(
        self,
        path,
        config: TrainConfig,
        resume: bool = False,
        force: bool = False,
        writer: bool = True,
        label: str = "",
    ):
        self.path = Path(path)
        self.config = config
        self.writer = writer
        self.label = label
        resumed = _claim(self.path, resume, force, writer, self._mismatch)
        if writer:
            with writing(self.path):
                (self.path / "eval").mkdir(parents=True, exist_ok=True)
                if not resumed:
                    self._write_config()
        distributed.barrier("jaxogn-rundir-ready")
        self._checkpoints = None

    @property
    def method(self) -> str:
        return f"{self.config.method} {self.label}" if self.label else self.config.method

    # ---- config and metrics ---------------------------------------------------------------
    def _mismatch(self) -> str | None:
        if not (self.path / "config.json").exists():
            return "holds a sweep (sweep.json), not a single run"
        if read_config(self.path / "config.json") != self.config:
            return "--resume needs the same config as the run's config.json (it differs)"
        return None

    def _write_config(self) -> None:
        from jaxogn.version import __version__

        data = {**self.config.to_dict(), "method": self.method, "jaxogn_version": __version__}
        if self.label:
            data["sweep"] = self.label
        (self.path / "config.json").write_text(json.dumps(data, indent=2) + "\n")

    def log(self, record: dict) -> None:
        """Append one JSON line to metrics.jsonl."""
        if self.writer:
            with open(self.path / "metrics.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")

    def records(self) -> list[dict]:
        """The lines of metrics.jsonl (none if it is missing); ``RunDirError`` naming
        the first line that is not a JSON record (a truncated or edited file)."""
        path = self.path / "metrics.jsonl"
        if not path.exists():
            return []
        out = []
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                record = None
            if not isinstance(record, dict) or "chunk" not in record:
                raise RunDirError(
                    f"{path}:{number} is not a metrics record (truncated or edited?); "
                    "repair or delete that line, or start the run again with --force"
                )
            out.append(record)
        return out

    def trained_chunks(self) -> list[int]:
        """The chunks metrics.jsonl records as trained (its 'chunk' lines)."""
        return [r["chunk"] for r in self.records() if r.get("kind") == "chunk"]

    def truncate_after(self, chunk: int) -> None:
        """Drop metrics lines and evaluation files written after ``chunk`` (on resume)."""
        if not self.writer:
            return
        keep = [r for r in self.records() if r["chunk"] <= chunk]
        (self.path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in keep))
        steps = chunk * self.config.chunk_steps
        for f in (self.path / "eval").glob("step_*.npz"):
            if int(f.stem.split("_")[1]) > steps:
                f.unlink()

    def save_eval(self, step: int, arrays: dict[str, np.ndarray]) -> Path:
        path = self.path / "eval" / eval_name(step)
        if self.writer:
            np.savez_compressed(path, **arrays)
        return path

    # ---- checkpoints (a single run keeps its own) -------------------------------------
    @property
    def checkpoints(self) -> Checkpoints:
        if self._checkpoints is None:
            self._checkpoints = Checkpoints(self.path / "checkpoints")
        return self._checkpoints

    def close(self) -> None:
        if self._checkpoints is not None:
            self._checkpoints.close()
            self._checkpoints = None


class SweepDir:
    """A sweep's directory (see module docstring): ``runs`` holds one ``RunDir`` per
    point, in the order of ``points`` ((label, config) each)."""

    def __init__(
        self,
        path,
        config: TrainConfig,
        sweep: dict,
        points,
        resume: bool = False,
        force: bool = False,
        writer: bool = True,
    ):
        self.path = Path(path)
        self.writer = writer
        spec = {
            "config": config.to_dict(),
            "sweep": normalised(sweep),
            "points": [name for name, _ in points],
        }
        self._spec = json.loads(json.dumps(spec))  # as read back (tuples become lists)
        resumed = _claim(self.path, resume, force, writer, self._mismatch)
        if writer:
            with writing(self.path):
                self.path.mkdir(parents=True, exist_ok=True)
            if not resumed:
                (self.path / SWEEP_FILE).write_text(json.dumps(self._spec, indent=2) + "\n")
        distributed.barrier("jaxogn-sweepdir-ready")
        self.runs = [
            RunDir(self.path / name, c, resume=resumed, writer=writer, label=name)
            for name, c in points
        ]
        self.checkpoints = Checkpoints(self.path / "checkpoints")

    def _mismatch(self) -> str | None:
        if not (self.path / SWEEP_FILE).exists():
            return "holds a single run, not a sweep (no sweep.json)"
        if json.loads((self.path / SWEEP_FILE).read_text()) != self._spec:
            return "--resume needs the same config and sweep as its sweep.json (they differ)"
        return None

    def write(self, name: str, text: str) -> Path:
        path = self.path / name
        if self.writer:
            path.write_text(text)
        return path


def _ignore_closed_loop_reports() -> None:
    """After a failed restore, tensorstore's other reads still finish and report to the
    asyncio loop orbax has closed; drop those reports (unraisable RuntimeErrors)."""
    previous = sys.unraisablehook

    def hook(unraisable):
        error = unraisable.exc_value
        if not (isinstance(error, RuntimeError) and "Event loop is closed" in str(error)):
            previous(unraisable)

    sys.unraisablehook = hook


def read_sweep(path: Path) -> dict:
    """A sweep.json: {'config': TrainConfig, 'sweep': {name: values}, 'points': labels}."""
    spec = json.loads((Path(path) / SWEEP_FILE).read_text())
    return {**spec, "config": TrainConfig.from_dict(spec["config"])}


def without_empty(tree):
    """``tree`` with its zero-size arrays as None: orbax cannot save them (an env state
    may hold some, e.g. Brax's)."""
    return jax.tree.map(lambda x: None if x.size == 0 else x, tree)


def with_empty(abstract, restored):
    """``restored`` (a ``without_empty`` tree) with the zero-size arrays of
    ``abstract`` (``jax.ShapeDtypeStruct`` or NumPy leaves) made again."""

    def fill(want, got):
        if want.size:
            return got
        if isinstance(want, jax.ShapeDtypeStruct):
            return jnp.zeros(want.shape, want.dtype, device=want.sharding)
        return np.zeros(want.shape, want.dtype)

    return jax.tree.map(fill, abstract, restored)


class Checkpoints:
    """Orbax checkpoints of a ``TrainState`` (raw PRNG key data), or of any pytree, by
    step (chunk), keeping the last ``keep``. Saving is collective: every process of a
    multi-host job calls ``save`` and writes its own shards; orbax's primary host
    (process 0) writes the metadata."""

    def __init__(self, path, keep: int = 2):
        self.path = Path(path)
        self.keep = keep
        self._manager = None

    @property
    def manager(self) -> ocp.CheckpointManager:
        if self._manager is None:
            options = ocp.CheckpointManagerOptions(max_to_keep=self.keep, create=True)
            self._manager = ocp.CheckpointManager(
                self.path.absolute(),
                options=options,
                item_handlers=ocp.StandardCheckpointHandler(),
            )
        return self._manager

    def save(self, chunk: int, state) -> None:
        """Save the whole train state after ``chunk`` chunks (asynchronously)."""
        self.manager.save(chunk, args=ocp.args.StandardSave(without_empty(state)))

    def latest(self) -> int | None:
        if not self.path.exists():
            return None
        return self.manager.latest_step()

    def saved_runs(self, chunk: int, state: tuple[str, ...] = ()) -> int:
        """Length of the run axis (padding included) of the state saved at ``chunk``
        (under the keys ``state`` of the saved tree)."""
        with self._readable(chunk):
            tree = self.manager.item_metadata(chunk).tree
            for key in state:
                tree = tree[key]
            return jax.tree.leaves(tree["seeds"])[0].shape[0]

    def restore(self, chunk: int, abstract):
        """The state saved at ``chunk`` with the shapes, dtypes and shardings of
        ``abstract`` (a pytree of ``jax.ShapeDtypeStruct``)."""
        with self._readable(chunk):
            args = ocp.args.StandardRestore(without_empty(abstract))
            return with_empty(abstract, self.manager.restore(chunk, args=args))

    @contextlib.contextmanager
    def _readable(self, chunk: int):
        """Any failure to read checkpoint ``chunk`` (truncated or missing files) as a
        ``RunDirError`` naming it and the other checkpoints."""
        if chunk not in self.manager.all_steps():
            raise RunDirError(f"{self.path / str(chunk)}: no such checkpoint ({self._saved()})")
        try:
            yield
        except Exception as e:  # noqa: BLE001 - orbax and tensorstore raise many kinds
            _ignore_closed_loop_reports()
            reason = " ".join(str(e).split())[:160] or type(e).__name__
            raise RunDirError(
                f"{self.path / str(chunk)}: checkpoint unreadable, truncated or incomplete "
                f"({type(e).__name__}: {reason}); {self._others(chunk)}"
            ) from None

    def _others(self, chunk: int) -> str:
        """The fix for an unreadable checkpoint ``chunk``: the others, or retraining."""
        others = [s for s in sorted(self.manager.all_steps()) if s != chunk]
        if not others:
            return "no other checkpoint is saved: retrain with --force"
        return "use " + " or ".join(f"{self.path / str(s)}" for s in others) + ", or retrain"

    def _saved(self) -> str:
        steps = sorted(self.manager.all_steps())
        return "saved: " + (", ".join(f"checkpoints/{s}" for s in steps) if steps else "none")

    def close(self) -> None:
        if self._manager is not None:
            self._manager.wait_until_finished()
            self._manager.close()
            self._manager = None
