"""``jaxogn.train``: one call from Python that trains a configuration into a run
directory, as ``jaxogn train`` does, and returns its evaluation summaries::

    result = jaxogn.train(algo="td3", repr="none", preset="smoke", num_seeds=2)
    result.final.mean["sr"], result.final.per_seed["spl"], result.run_dir

The configuration resolves as on the command line: the preset's defaults, then a
config file or ``TrainConfig`` (``config=``), then keyword fields, then ``set_fields``
strings (``"agent.gamma=0.98"``), each checked (``ConfigError``, one line).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jaxogn import config_files
from jaxogn.config import TrainConfig

#: Keyword shorthands of ``train``: name -> (section, field) of the config.
SHORTHANDS = {"algo": ("agent", "algo"), "representation": ("repr", None)}


@dataclass(frozen=True)
class EvalSummary:
    """One evaluation of a run (a metrics.jsonl evaluation line).

    Attributes:
        step: env steps per seed when it ran.  chunk: chunks trained.
        per_seed: metric -> (num_seeds,) values: OGN runs 'sr', 'spl', 'dts' (m) and
            'return'; other envs 'return' and 'length'.
    """

    step: int
    chunk: int
    per_seed: dict[str, np.ndarray]

    @property
    def mean(self) -> dict[str, float]:
        """metric -> its mean over seeds."""
        return {k: float(np.mean(v)) for k, v in self.per_seed.items()}

    @staticmethod
    def from_record(record: dict) -> EvalSummary:
        """The per-seed metrics (one number per seed) of an evaluation record."""
        per_seed = {}
        for key, value in record.items():
            values = np.asarray(value) if isinstance(value, list) else None
            if values is not None and values.ndim == 1 and values.dtype.kind in "biuf":
                per_seed[key] = values.astype(float)
        return EvalSummary(int(record["step"]), int(record["chunk"]), per_seed)


@dataclass(frozen=True)
class TrainResult:
    """What ``train`` returns.

    Attributes:
        run_dir: the run directory (config.json, metrics.jsonl, eval/, checkpoints/).
        config: the resolved config.  evaluations: one summary per evaluation, in
            order.  records: every metrics record of this call (chunks, evaluations).
    """

    run_dir: Path
    config: TrainConfig
    evaluations: list[EvalSummary]
    records: list[dict]

    @property
    def final(self) -> EvalSummary:
        """The last evaluation."""
        if not self.evaluations:
            raise ValueError(f"{self.run_dir}: no evaluation ran (see config.eval_chunks)")
        return self.evaluations[-1]


def _field_layer(fields: dict) -> dict:
    """Keyword fields as an override layer: ``algo``, ``repr`` (a kind name or a table)
    and ``representation`` (a table) are shorthands; ``agent`` is a table; the rest
    are ``TrainConfig`` fields."""
    layer: dict = {}
    for name, value in fields.items():
        if name == "repr" and isinstance(value, str):
            layer.setdefault("repr", {})["kind"] = value
        elif name in SHORTHANDS:
            section, field = SHORTHANDS[name]
            table = layer.setdefault(section, {})
            table.update(value if field is None else {field: value})
        elif name in config_files.SECTIONS:
            layer.setdefault(name, {}).update(value)
        else:
            layer[name] = value
    return layer


def resolve_config(config=None, set_fields: Sequence[str] = (), **fields) -> TrainConfig:
    """The ``TrainConfig`` that ``train`` would run (see the module docstring)."""
    layers = []
    if isinstance(config, TrainConfig):
        layers.append(config.to_dict())
    elif config is not None:
        layers.append(config_files.load_file(config))
    layers.append(_field_layer(fields))
    layers.append(config_files.parse_set(set_fields))
    return config_files.resolve(layers)


def train(
    config=None,
    *,
    out=None,
    set_fields: Sequence[str] = (),
    log: Sequence[str] = (),
    resume: bool = False,
    force: bool = False,
    progress: bool = False,
    **fields,
) -> TrainResult:
    """Train a configuration into a run directory; returns its summaries.

    Args:
        config: a ``TrainConfig``, a config file (.toml, .yaml, a run's config.json),
            or None (the defaults of ``jaxogn train``).
        out: run directory (default: runs/<method>-<preset>, as ``jaxogn train``).
        set_fields: ``"section.field=value"`` overrides, as ``--set``.
        log: tracking writers beside metrics.jsonl ('csv', 'tensorboard', 'wandb').
        resume, force: continue or overwrite an existing run directory.
        progress: show the progress bar.
        fields: config fields, e.g. ``algo="sac"``, ``repr="none"``, ``preset="smoke"``,
            ``num_seeds=2``, ``agent={"gamma": 0.98}``, ``task={"episode_time": 20.0}``.
    """
    from jaxogn.cli.main import default_run_dir
    from jaxogn.experiment import runner
    from jaxogn.experiment.tracking import Tracking, parse_log

    resolved = resolve_config(config, set_fields, **fields)
    out = Path(out) if out is not None else default_run_dir(resolved)
    writers = parse_log(",".join(log))
    tracking = Tracking(out, writers, resolved.to_dict(), resolved.chunk_steps)
    try:
        _, records = runner.run(
            resolved, out, resume=resume, force=force, progress=progress, on_record=tracking
        )
    finally:
        tracking.close()
    evaluations = [EvalSummary.from_record(r) for r in records if r["kind"] == "eval"]
    return TrainResult(out, resolved, evaluations, records)
