"""Run directories: config, metrics log, evaluation arrays and orbax checkpoints.

Layout::

    RUN/config.json          resolved TrainConfig (+ method, jaxogn version)
    RUN/metrics.jsonl        one JSON line per chunk and per evaluation
    RUN/eval/step_<N>.npz    per-episode arrays at env step N (per seed)
    RUN/checkpoints/<chunk>/ orbax checkpoints of the whole TrainState
    RUN/figures/             figures of ``jaxogn report``

A run directory is never silently overwritten: opening an existing one needs
``resume=True`` (continue from its last checkpoint, with the same config) or
``force=True`` (delete it first).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from jaxogn.config import TrainConfig


class RunDirError(ValueError):
    """A run directory clash or mismatch, with a one-line reason."""


def eval_name(step: int) -> str:
    return f"step_{step:07d}.npz"


class RunDir:
    """A run directory opened for writing (see module docstring)."""

    def __init__(
        self,
        path,
        config: TrainConfig,
        resume: bool = False,
        force: bool = False,
        writer: bool = True,
    ):
        self.path = Path(path)
        self.config = config
        self.writer = writer
        exists = (self.path / "config.json").exists() or (self.path / "metrics.jsonl").exists()
        if exists and resume:
            saved = json.loads((self.path / "config.json").read_text())
            saved = {k: v for k, v in saved.items() if k in config.to_dict()}
            if TrainConfig.from_dict(saved) != config:
                raise RunDirError(
                    f"{self.path}: --resume needs the same config as the run's "
                    "config.json (it differs)"
                )
        elif exists and not force:
            raise RunDirError(
                f"{self.path} already holds a run; pass --resume to continue it "
                "or --force to overwrite it"
            )
        elif exists and force and writer:
            shutil.rmtree(self.path)
        elif resume and not exists:
            raise RunDirError(f"{self.path}: nothing to resume (no config.json)")
        if writer:
            (self.path / "eval").mkdir(parents=True, exist_ok=True)
            if not exists or not resume:
                self._write_config()
        self._manager = None

    # ---- config and metrics ---------------------------------------------------------------
    def _write_config(self) -> None:
        from jaxogn import __version__

        data = {
            **self.config.to_dict(),
            "method": self.config.method,
            "jaxogn_version": __version__,
        }
        (self.path / "config.json").write_text(json.dumps(data, indent=2) + "\n")

    def log(self, record: dict) -> None:
        """Append one JSON line to metrics.jsonl."""
        if self.writer:
            with open(self.path / "metrics.jsonl", "a") as f:
                f.write(json.dumps(record) + "\n")

    def records(self) -> list[dict]:
        path = self.path / "metrics.jsonl"
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]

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

    # ---- checkpoints ----------------------------------------------------------------------
    @property
    def manager(self) -> ocp.CheckpointManager:
        if self._manager is None:
            options = ocp.CheckpointManagerOptions(max_to_keep=2, create=True)
            self._manager = ocp.CheckpointManager(
                (self.path / "checkpoints").absolute(), options=options
            )
        return self._manager

    def save_checkpoint(self, chunk: int, state) -> None:
        """Save the whole train state (raw PRNG key data) after ``chunk`` chunks."""
        self.manager.save(chunk, args=ocp.args.StandardSave(state))

    def latest_chunk(self) -> int | None:
        if not (self.path / "checkpoints").exists():
            return None
        return self.manager.latest_step()

    def restore_checkpoint(self, template, chunk: int | None = None):
        """Restore the state saved after ``chunk`` (default: the latest) into the
        structure, shapes and shardings of ``template``."""
        chunk = self.latest_chunk() if chunk is None else chunk
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, template)
        return self.manager.restore(chunk, args=ocp.args.StandardRestore(abstract))

    def close(self) -> None:
        if self._manager is not None:
            self._manager.wait_until_finished()
            self._manager.close()
            self._manager = None
