"""``jaxogn render EVAL_FILE``: replay an evaluated flight through MuJoCo's renderer."""

from __future__ import annotations

import argparse
import sys
import zipfile
from pathlib import Path

import numpy as np

from jaxogn.analysis.render import (
    CAMERAS,
    DEFAULT_STEP_DT,
    FORMATS,
    GLUnavailableError,
    episode_from_eval,
    render_trajectory,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxogn render", description="Replay one evaluation episode through MuJoCo."
    )
    parser.add_argument("eval_file", type=Path, help="evaluation .npz (eval/step_<N>.npz)")
    parser.add_argument("--seed", type=int, default=0, help="seed index (default 0)")
    parser.add_argument("--target", type=int, default=0, help="target index, 0..23 (default 0)")
    parser.add_argument("--trial", type=int, default=0, help="trial index (default 0)")
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("flight.gif"),
        help=f"output: {', '.join(FORMATS)} (default flight.gif)",
    )
    parser.add_argument(
        "--fps", type=float, default=25.0, help="frames per second (default %(default)s)"
    )
    parser.add_argument("--width", type=int, default=480, help="pixels (default %(default)s)")
    parser.add_argument("--height", type=int, default=360, help="pixels (default %(default)s)")
    parser.add_argument(
        "--camera",
        choices=CAMERAS,
        default="chase",
        help="chase: behind the vehicle, the target in view; overview: the whole arena "
        "(default %(default)s)",
    )
    parser.add_argument(
        "--dt",
        type=float,
        default=DEFAULT_STEP_DT,
        help="sample spacing in s when the file has no 'times' array (default %(default)s)",
    )
    return parser


def _read_eval(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an evaluation .npz; ValueError (one line) when it is missing, not
    a NumPy archive or truncated."""
    if not path.is_file():
        raise ValueError(f"no such evaluation file: {path}")
    hint = "give an eval/step_<N>.npz of a run, or write one with jaxogn eval RUN --out FILE"
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a NumPy .npz archive (or is truncated); {hint}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path}: unreadable .npz ({type(e).__name__}: {e}); {hint}") from None


def main(argv=None) -> int:
    """``jaxogn render EVAL_FILE [--seed --target --trial --out ...]``.

    Exit status 0 on success, 2 on bad input (one-line reason on stderr), 1 when no
    GL backend can render.
    """
    args = build_parser().parse_args(argv)
    try:
        data = _read_eval(args.eval_file)
        episode = episode_from_eval(data, args.seed, args.target, args.trial)
        out = render_trajectory(
            episode["positions"],
            episode["yaw"],
            episode["target"],
            args.out,
            fps=args.fps,
            width=args.width,
            height=args.height,
            dt=episode["times"] if episode["times"] is not None else args.dt,
            camera=args.camera,
            obstacles=episode["obstacles"],
        )
    except ValueError as err:
        print(f"jaxogn render: {err}", file=sys.stderr)
        return 2
    except GLUnavailableError as err:
        print(f"jaxogn render: {err}", file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0
