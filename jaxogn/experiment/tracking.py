"""Experiment tracking: the metrics records of a run as scalars for CSV, TensorBoard
and Weights & Biases, beside the ``metrics.jsonl`` that the run directory always keeps.

``scalars(record)`` turns a chunk or evaluation record into tagged numbers, per seed
and as the seed mean::

    train/critic_loss/seed_0, train/critic_loss/mean, train/episode_return/mean, ...
    train/steps_per_s                                   (one number per chunk)
    eval/sr/seed_0, eval/sr/mean, eval/spl/mean, eval/return/mean, ...

(only values that are one number, or one per seed, are tracked; per-target tables
stay in metrics.jsonl). Each writer has one interface, ``write(step, scalars)`` and
``close()``; ``Tracking`` routes a run's records (each sweep point to its own
directory) to the writers named by ``--log``:

    csv          RUN/scalars.csv: step,tag,value rows (long format)
    tensorboard  RUN/tensorboard/ event files (the tensorboardX package: no
                 TensorFlow or torch)
    wandb        a W&B run in RUN/wandb/ (the wandb client; WANDB_MODE=offline keeps
                 it local, ``wandb sync`` uploads it later)

A resumed run rewinds each writer to the resumed chunk first (CSV rows after it are
dropped, TensorBoard purges later events, W&B continues the same run id).
"""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np

#: ``--log`` choices; jsonl (metrics.jsonl) is always written.
LOGGERS = ("jsonl", "csv", "tensorboard", "wandb")
#: Writer -> (module it needs, extra that installs it).
NEEDS = {"tensorboard": ("tensorboardX", "tensorboard"), "wandb": ("wandb", "wandb")}
#: Record fields that are bookkeeping, not metrics.
_SKIP = ("kind", "chunk", "step", "sweep", "seconds")
_PREFIX = {"chunk": "train", "eval": "eval"}


class TrackingError(ValueError):
    """A bad ``--log`` value or a missing writer package (one-line reason)."""


def parse_log(text: str) -> tuple[str, ...]:
    """``'jsonl,csv,tensorboard'`` -> ('csv', 'tensorboard'): the writers beside
    metrics.jsonl, each checked to be known and importable."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    for name in names:
        if name not in LOGGERS:
            raise TrackingError(f"--log {name!r}: choose from {', '.join(LOGGERS)}")
        module, extra = NEEDS.get(name, (None, None))
        if module and importlib.util.find_spec(module) is None:
            raise TrackingError(
                f"--log {name} needs the {module} package: pip install 'jaxogn[{extra}]'"
            )
    return tuple(n for n in names if n != "jsonl")


def scalars(record: dict) -> dict[str, float]:
    """The tracked numbers of a chunk or evaluation record (others: none)."""
    prefix = _PREFIX.get(record.get("kind"))
    if prefix is None:
        return {}
    flat = dict(record.get("losses", {}))
    flat.update({k: v for k, v in record.items() if k not in (*_SKIP, "losses")})
    out = {}
    for name, value in flat.items():
        values = np.asarray(value, float) if _numeric(value) else None
        if values is None or values.ndim > 1:
            continue
        if values.ndim == 0:
            out[f"{prefix}/{name}"] = float(values)
            continue
        out.update({f"{prefix}/{name}/seed_{i}": float(v) for i, v in enumerate(values)})
        out[f"{prefix}/{name}/mean"] = float(values.mean())
    return out


def _numeric(value) -> bool:
    try:
        return np.asarray(value).dtype.kind in "biuf"
    except ValueError:  # ragged lists
        return False


class Writer(Protocol):
    """One tracking backend of one run directory."""

    def write(self, step: int, values: dict[str, float]) -> None:
        """Record ``values`` (tag -> number) at env step ``step`` (per seed)."""

    def close(self) -> None:
        """Flush and release the backend."""


class CsvWriter:
    """RUN/scalars.csv with step,tag,value rows; ``resume_step`` drops later rows."""

    HEADER = ("step", "tag", "value")

    def __init__(self, run_dir: Path, config: dict, resume_step: int | None):
        self.path = Path(run_dir) / "scalars.csv"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        rows = self._rows_until(resume_step) if resume_step is not None else []
        with open(self.path, "w", newline="") as f:
            csv.writer(f).writerows([self.HEADER, *rows])

    def _rows_until(self, step: int) -> list[list[str]]:
        if not self.path.exists():
            return []
        with open(self.path, newline="") as f:
            return [r for r in list(csv.reader(f))[1:] if int(r[0]) <= step]

    def write(self, step: int, values: dict[str, float]) -> None:
        with open(self.path, "a", newline="") as f:
            csv.writer(f).writerows([step, tag, repr(v)] for tag, v in values.items())

    def close(self) -> None:
        """Nothing is held open between writes."""


class TensorBoardWriter:
    """Event files under RUN/tensorboard/ through tensorboardX's ``SummaryWriter``."""

    def __init__(self, run_dir: Path, config: dict, resume_step: int | None):
        from tensorboardX import SummaryWriter

        purge = resume_step + 1 if resume_step is not None else None
        self.writer = SummaryWriter(str(Path(run_dir) / "tensorboard"), purge_step=purge)
        self.writer.add_text("config", f"```\n{json.dumps(config, indent=2)}\n```", 0)

    def write(self, step: int, values: dict[str, float]) -> None:
        for tag, value in values.items():
            self.writer.add_scalar(tag, value, step)
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class WandbWriter:
    """A W&B run in RUN/wandb/ (project ``WANDB_PROJECT`` or 'jaxogn', named after the
    run directory, the config as its config); its id is kept in RUN/wandb/run_id so a
    resumed run continues it."""

    def __init__(self, run_dir: Path, config: dict, resume_step: int | None):
        import wandb

        root = Path(run_dir) / "wandb"
        root.mkdir(parents=True, exist_ok=True)
        id_file = root / "run_id"
        run_id = id_file.read_text().strip() if id_file.exists() else uuid.uuid4().hex[:8]
        id_file.write_text(run_id + "\n")
        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "jaxogn"),
            dir=str(run_dir),
            name=Path(run_dir).name,
            id=run_id,
            resume="allow",
            config=config,
            reinit="create_new",
        )

    def write(self, step: int, values: dict[str, float]) -> None:
        self.run.log(values, step=step)

    def close(self) -> None:
        self.run.finish()


WRITERS: dict[str, Callable[..., Writer]] = {
    "csv": CsvWriter,
    "tensorboard": TensorBoardWriter,
    "wandb": WandbWriter,
}


class Tracking:
    """Routes a run's metrics records (``runner.run``'s ``on_record``) to ``writers``
    in ``out_dir`` (a sweep point's records to ``out_dir/<label>``). Writers open at
    a run's first (compile) record, which says the chunk it starts from; ``chunk_steps``
    turns that into the env step to rewind to."""

    def __init__(self, out_dir, writers: tuple[str, ...], config: dict, chunk_steps: int):
        self.out_dir = Path(out_dir)
        self.names = writers
        self.config = config
        self.chunk_steps = chunk_steps
        self.open: dict[str, list[Writer]] = {}

    def __call__(self, record: dict) -> None:
        from jaxogn.training import distributed

        if not self.names or not distributed.is_writer():
            return
        label = record.get("sweep", "")
        if label not in self.open:
            start = record.get("chunk", 0) * self.chunk_steps
            resume = start if start > 0 else None
            run_dir = self.out_dir / label if label else self.out_dir
            self.open[label] = [WRITERS[n](run_dir, self.config, resume) for n in self.names]
        values = scalars(record)
        if values:
            for writer in self.open[label]:
                writer.write(record["step"], values)

    def close(self) -> None:
        for writers in self.open.values():
            for writer in writers:
                writer.close()
        self.open = {}
