"""``jaxogn export RUN[/checkpoints/N] --format onnx|npz --out FILE [--seed I]``."""

from __future__ import annotations

from jaxogn.cli.flags import UsageError, add_cache_flag, nonneg_int


def add_export_parser(subparsers) -> None:
    """Add the ``export`` subcommand to ``subparsers`` (argparse sub-parsers)."""
    from jaxogn.export import FORMATS

    p = subparsers.add_parser(
        "export",
        help="write one seed's evaluation policy as ONNX or NumPy .npz",
        description="Write one seed's deterministic evaluation policy as ONNX or NumPy .npz.",
    )
    p.add_argument("checkpoint", help="run directory (latest checkpoint) or RUN/checkpoints/N")
    p.add_argument("--format", choices=FORMATS, required=True, help="onnx or npz")
    p.add_argument("--out", required=True, help="file to write")
    p.add_argument(
        "--seed", type=nonneg_int, default=0, help="which seed of the run, 0-based (default 0)"
    )
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    add_cache_flag(p)
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    """Export the policy; bad input raises ``UsageError`` (exit status 2)."""
    from jaxogn.export import ExportError, export_policy

    try:
        out = export_policy(args.checkpoint, args.format, args.out, args.seed, force=args.force)
    except ExportError as e:
        raise UsageError(str(e)) from None
    print(f"wrote {out} (seed {args.seed}, {args.format})")
    return 0
