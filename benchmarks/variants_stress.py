"""A trained run flown under stronger variants than the presets: a paper-task run under
stronger wind, faster targets and wider randomisation, a run trained on wind (moving
targets, randomisation) under the same stronger wind (faster targets, wider
randomisation), an obstacles run among more and wider cylinders; a paper-task run also
under each part of the preset randomisation alone (the dynamics, the observation noise,
the action latency), to tell which part moves its success.

    python -m benchmarks.variants_stress RUN     # writes RUN/<level>.npz.json per level

Each level is a dict of variant fields (the presets' fields with a wider range) that
replaces the run's own (its other task overrides stay, as ``with_variants`` keeps them);
the run's latest checkpoint is evaluated with its protocol (its targets x its trials),
as ``jaxogn eval RUN --task NAME`` does for a preset, and the evaluation record is
written beside the run's other records, for ``benchmarks.variants_table``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from jaxogn.config import ConfigError, variant_fields
from jaxogn.experiment import runner
from jaxogn.experiment.rundir import RunDirError

#: Stronger wind and faster targets than the presets' 0.2-0.5 and 0.05-0.15 (m/s).
WIND = {
    "wind-0.5-1.0": {"wind": {"speed": (0.5, 1.0)}},
    "wind-1.0-1.5": {"wind": {"speed": (1.0, 1.5)}},
}
MOVING_TARGET = {
    "moving-target-0.2-0.3": {"target_motion": {"speed": (0.2, 0.3)}},
    "moving-target-0.4-0.5": {"target_motion": {"speed": (0.4, 0.5)}},
}
#: Randomisation about twice the preset's width: mass and thrust x0.8-1.2 (preset
#: 0.9-1.1), motor tau x0.5-2.0 (0.75-1.5), drag x0.25-2.0 (0.5-1.5), observation noise
#: std 0-0.04 (0-0.02), action latency 0-4 control periods (0-2; 4 is the most below
#: ``EnvParams.k_min`` = 5).
RANDOMISED = {
    "randomised-wide": {
        "randomisation": {
            "mass": (0.8, 1.2),
            "thrust": (0.8, 1.2),
            "motor_tau": (0.5, 2.0),
            "drag": (0.25, 2.0),
            "sensor_noise": (0.0, 0.04),
            "latency": (0, 4),
        }
    },
}
#: The preset randomisation's parts, each alone: every other field zero-width, the
#: part's own fields left out so that they keep the preset's ranges.
_ZERO_WIDTH = {
    "mass": (1.0, 1.0),
    "thrust": (1.0, 1.0),
    "motor_tau": (1.0, 1.0),
    "drag": (1.0, 1.0),
    "sensor_noise": (0.0, 0.0),
    "latency": (0, 0),
}
_PARTS = {
    "dynamics": ("mass", "thrust", "motor_tau", "drag"),
    "noise": ("sensor_noise",),
    "latency": ("latency",),
}
RANDOMISED_PARTS = {
    f"randomised-{part}-only": {
        "randomisation": {k: v for k, v in _ZERO_WIDTH.items() if k not in fields}
    }
    for part, fields in _PARTS.items()
}
#: Task a run was trained on (its ``config.task``'s variant fields) -> level name ->
#: variant fields; a run trained on a variant is flown at that variant's levels alone.
#: Obstacles: more cylinders than the preset's 3 (radius 0.05-0.15 m), and wider ones.
LEVELS = {
    (): WIND | MOVING_TARGET | RANDOMISED | RANDOMISED_PARTS,
    ("wind",): WIND,
    ("target_motion",): MOVING_TARGET,
    ("randomisation",): RANDOMISED,
    ("obstacles",): {
        "obstacles-5": {"obstacles": {"count": 5}},
        "obstacles-8": {"obstacles": {"count": 8}},
        "obstacles-r0.15-0.25": {"obstacles": {"radius": (0.15, 0.25)}},
    },
}


def main(run: Path) -> int:
    """Evaluate ``run`` at its levels; 0, or 2 with a one-line reason on stderr."""
    try:
        trainer, state, chunk = runner.restore(run)
        trained = variant_fields(trainer.config.task)
        if trained not in LEVELS:
            raise ConfigError(f"no stronger levels for a run trained on {trained}")
        step = chunk * trainer.config.chunk_steps
        for name, variants in LEVELS[trained].items():
            flown = runner.reconfigured(trainer, f"level {name}", variants=variants)
            record = runner.eval_record(flown, flown.evaluate(state), chunk, step)
            (run / f"{name}.npz.json").write_text(json.dumps(record) + "\n")
            print(f"{name}: SR {sum(record['sr']) / len(record['sr']):.3f}", flush=True)
    except (ConfigError, RunDirError, FileNotFoundError) as e:
        print(f"variants_stress: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(Path(sys.argv[1])))
