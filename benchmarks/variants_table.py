"""The variants' table: policies evaluated under each task variant.

    python -m benchmarks.variants_table DIR    # writes DIR/table.md

``DIR`` holds one folder per training run: its ``config.json`` and ``metrics.jsonl``
(the last evaluation, on the task it was trained on, is one row) and, for a run
evaluated under other variants as ``jaxogn eval RUN --task NAME --out RUN/NAME.npz``
leaves it (or ``benchmarks.variants_stress``, for its stronger levels), each ``NAME.npz.json`` (the
evaluation record: per-seed SR, SPL and DTS), the presets first.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from jaxogn.analysis.stats import mean_interval
from jaxogn.config import TASK_PRESETS, variant_fields


def trained_on(config: dict) -> str:
    """The ``--task`` preset whose variant fields a run's config turns on."""
    variants = variant_fields(config["task"])
    return next(name for name, preset in TASK_PRESETS.items() if variant_fields(preset) == variants)


def records(run: Path, trained: str) -> dict[str, dict]:
    """Task evaluated on -> evaluation record (the training task's, ``trained``, from the
    run's record)."""
    lines = [json.loads(x) for x in (run / "metrics.jsonl").open()]
    out = {trained: [r for r in lines if r["kind"] == "eval"][-1]}
    names = {p.name.removesuffix(".npz.json") for p in run.glob("*.npz.json")}
    for task in [t for t in TASK_PRESETS if t in names] + sorted(names - set(TASK_PRESETS)):
        out[task] = json.loads((run / f"{task}.npz.json").read_text())
    return out


def table(root: Path) -> str:
    rows = [
        "| method | trained on | evaluated on | SR mean [95 % CI] | SR per seed | SPL | DTS (m) |",
        "|---|---|---|---|---|---:|---:|",
    ]
    for run in sorted(p for p in root.iterdir() if (p / "metrics.jsonl").exists()):
        config = json.loads((run / "config.json").read_text())
        trained = trained_on(config)
        for task, rec in records(run, trained).items():
            sr = np.asarray(rec["sr"])
            lo, hi = mean_interval(sr)
            seeds = ", ".join(f"{x:.2f}" for x in sr)
            rows.append(
                f"| {config['method']} | {trained} | {task} | {sr.mean():.3f} [{lo:.3f}, {hi:.3f}] "
                f"| {seeds} | {np.mean(rec['spl']):.3f} | {np.mean(rec['dts']):.3f} |"
            )
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    root = Path(sys.argv[1])
    (root / "table.md").write_text(table(root))
    print((root / "table.md").read_text())
