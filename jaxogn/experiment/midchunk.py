"""Time-based checkpoints, inside a chunk too, so that an interrupt keeps its work.

A chunk can outlast a user's patience (a paper-preset chunk takes about 19 minutes on
a 2-core CPU). Besides the chunk checkpoints (``rundir.Checkpoints``), the host loop
saves once ``minutes`` have passed since the last save: at a chunk's end the chunk
checkpoint, inside a chunk a *partial* one, ``RUN/checkpoints-partial/<iteration>/``,
holding the train state after a block, the chunk's log sums so far and its seconds.

The blocks' sums are added in order into one running sum, with or without a partial
checkpoint, so a chunk resumed from one adds its remaining blocks to the same sum as an
uninterrupted chunk: the same state and the same metrics records. Only the latest
partial checkpoint is kept, and none once the run is done; a resume uses it when it
lies beyond the last chunk checkpoint and the run still fits it (the same block length
and device count), else the chunk checkpoint.
"""

from __future__ import annotations

import functools
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np

from jaxogn.experiment.rundir import Checkpoints

PARTIAL_DIR = "checkpoints-partial"


class Timer:
    """Whether ``minutes`` of wall time have passed since the last ``reset``."""

    def __init__(self, minutes: float):
        self.period = 60.0 * minutes
        self.reset()

    def reset(self) -> None:
        self.last = time.monotonic()

    def due(self) -> bool:
        return time.monotonic() - self.last >= self.period


def add_sums(block_sums: list[dict]) -> dict:
    """The blocks' log sums (host arrays) added in order: the running sum of a chunk."""
    return functools.reduce(lambda a, b: jax.tree.map(np.add, a, b), block_sums)


@dataclass(frozen=True)
class Partial:
    """A restored partial checkpoint: ``state`` after ``blocks`` blocks of chunk
    ``chunk``, those blocks' summed logs ``sums`` and their wall time ``seconds``."""

    state: object
    sums: dict
    chunk: int
    blocks: int
    seconds: float


class PartialCheckpoints:
    """The partial checkpoints of a run (or sweep) whose chunk checkpoints live in
    ``checkpoints`` (see module docstring); steps are the env iteration saved at."""

    def __init__(self, checkpoints: Checkpoints):
        self.store = Checkpoints(Path(checkpoints.path).with_name(PARTIAL_DIR), keep=1)

    def save(self, state, sums: dict, seconds: float) -> None:
        """Save ``state`` (after a block) with the chunk's summed logs and seconds."""
        item = {"state": state, "sums": sums, "seconds": np.asarray(seconds, np.float64)}
        self.store.save(int(state.iteration), item)

    def usable(self, trainer, after_chunk: int) -> int | None:
        """The latest partial checkpoint's iteration if it lies inside chunk
        ``after_chunk + 1`` or later, on a block boundary of ``trainer`` and in its
        layout (saved on as many devices); else None."""
        step = self.store.latest()
        per_chunk = trainer.config.iterations_per_chunk
        if step is None or step <= after_chunk * per_chunk:
            return None
        if (step % per_chunk) % trainer.block_iterations:
            return None
        complete = self.store.saved_runs(step, ("state",)) == trainer.layout.padded_runs
        return step if complete else None

    def restore(self, trainer, step: int) -> Partial:
        """The partial checkpoint at iteration ``step`` in ``trainer``'s layout."""
        state = trainer.abstract_state()
        sums = trainer.block.eval_shape(state)[1]
        abstract = {
            "state": state,
            "sums": jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), sums),
            "seconds": np.zeros((), np.float64),
        }
        item = self.store.restore(step, abstract)
        per_chunk = trainer.config.iterations_per_chunk
        return Partial(
            state=item["state"],
            sums=jax.tree.map(np.asarray, item["sums"]),
            chunk=step // per_chunk + 1,
            blocks=(step % per_chunk) // trainer.block_iterations,
            seconds=float(item["seconds"]),
        )

    def discard(self, writer: bool) -> None:
        """Delete the partial checkpoints (a finished run's are superseded); only the
        ``writer`` process deletes."""
        self.store.close()
        if writer:
            shutil.rmtree(self.store.path, ignore_errors=True)

    def close(self) -> None:
        self.store.close()
