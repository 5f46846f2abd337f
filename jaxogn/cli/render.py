"""``jaxogn render EVAL_FILE``: replay an evaluated flight through MuJoCo's renderer."""

from __future__ import annotations

import argparse
import sys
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


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxogn render", description="Replay one evaluation episode through MuJoCo."
    )
    parser.add_argument("eval_file", type=Path, help="evaluation .npz (eval/step_<N>.npz)")
    parser.add_argument("--seed", type=int, default=0, help="seed index")
    parser.add_argument("--target", type=int, default=0, help="target index (0..23)")
    parser.add_argument("--trial", type=int, default=0, help="trial index")
    parser.add_argument("--out", type=Path, default=Path("flight.gif"), help=", ".join(FORMATS))
    parser.add_argument("--fps", type=float, default=25.0)
    parser.add_argument("--width", type=int, default=480)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--camera", choices=CAMERAS, default="overview")
    parser.add_argument(
        "--dt",
        type=float,
        default=DEFAULT_STEP_DT,
        help="sample spacing in s when the file has no 'times' array",
    )
    return parser


def main(argv=None) -> int:
    """``jaxogn render EVAL_FILE [--seed --target --trial --out ...]``.

    Exit status 0 on success, 2 on bad input (one-line reason on stderr), 1 when no
    GL backend can render.
    """
    args = _parser().parse_args(argv)
    try:
        if not args.eval_file.is_file():
            raise ValueError(f"no such evaluation file: {args.eval_file}")
        with np.load(args.eval_file) as data:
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
        )
    except ValueError as err:
        print(f"jaxogn render: {err}", file=sys.stderr)
        return 2
    except GLUnavailableError as err:
        print(f"jaxogn render: {err}", file=sys.stderr)
        return 1
    print(f"wrote {out}")
    return 0
