"""A trained run flown under stronger variants than the presets: a paper-task run under
stronger wind and faster targets, a run trained on wind (moving targets) under the same
stronger wind (faster targets), an obstacles run among more and wider cylinders.

    python results/variants/stress.py RUN     # writes RUN/<level>.npz.json per level

Each level is a ``TrainConfig.task`` dict (the presets' fields with a wider range);
the run's latest checkpoint is evaluated with its protocol (24 targets x its trials),
as ``jaxogn eval RUN --task NAME`` does for a preset, and the evaluation record is
written beside the run's other records, for ``make_table.py``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from jaxogn.experiment import runner

#: Stronger wind and faster targets than the presets' 0.2-0.5 and 0.05-0.15 (m/s).
WIND = {
    "wind-0.5-1.0": {"wind": {"speed": (0.5, 1.0)}},
    "wind-1.0-1.5": {"wind": {"speed": (1.0, 1.5)}},
}
MOVING_TARGET = {
    "moving-target-0.2-0.3": {"target_motion": {"speed": (0.2, 0.3)}},
    "moving-target-0.4-0.5": {"target_motion": {"speed": (0.4, 0.5)}},
}
#: Task a run was trained on (its ``config.task``'s variant fields) -> level name ->
#: task dict; a run trained on a variant is flown at that variant's levels alone.
#: Obstacles: more cylinders than the preset's 3 (radius 0.05-0.15 m), and wider ones.
LEVELS = {
    (): WIND | MOVING_TARGET,
    ("wind",): WIND,
    ("target_motion",): MOVING_TARGET,
    ("obstacles",): {
        "obstacles-5": {"obstacles": {"count": 5}},
        "obstacles-8": {"obstacles": {"count": 8}},
        "obstacles-r0.15-0.25": {"obstacles": {"radius": (0.15, 0.25)}},
    },
}


def main(run: Path) -> None:
    trainer, state, chunk = runner.restore(run)
    step = chunk * trainer.config.chunk_steps
    trained = tuple(sorted(trainer.config.task))
    if trained not in LEVELS:
        print(f"stress.py: no stronger levels for a run trained on {trained}", file=sys.stderr)
        sys.exit(2)
    for name, task in LEVELS[trained].items():
        flown = runner.reconfigured(trainer, f"level {name}", task=task)
        record = runner.eval_record(flown, flown.evaluate(state), chunk, step)
        (run / f"{name}.npz.json").write_text(json.dumps(record) + "\n")
        sr = sum(record["sr"]) / len(record["sr"])
        print(f"{name}: SR {sr:.3f}", flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
