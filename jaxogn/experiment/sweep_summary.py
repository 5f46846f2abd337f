"""The side-by-side table of a sweep's points (``OUT/sweep.md`` and ``sweep.csv``),
from each point's metrics records."""

from __future__ import annotations

import numpy as np

from jaxogn.analysis.tables import markdown_table


def summary(runs: dict[str, list[dict]]) -> tuple[list[str], list[list[str]]]:
    """Side-by-side table of a sweep: point -> its metrics records (metrics.jsonl).

    One row per point: the last evaluation's SR, SPL, DTS and return, and the last
    chunk's training episode return, each mean +/- std over seeds ('-' before any).
    """
    header = ["point", "step", "SR", "SPL", "DTS", "return", "train return"]
    rows = []
    for name, records in runs.items():
        evals = [r for r in records if r["kind"] == "eval"]
        chunks = [r for r in records if r["kind"] == "chunk"]
        last = evals[-1] if evals else None
        row = [name, str(last["step"]) if last else "-"]
        row += [_mean_std(last[k]) if last else "-" for k in ("sr", "spl", "dts", "return")]
        row.append(_mean_std(chunks[-1]["episode_return"]) if chunks else "-")
        rows.append(row)
    return header, rows


def _mean_std(values) -> str:
    v = np.asarray(values, float)
    return f"{np.mean(v):.3f} +/- {np.std(v):.3f}"


def markdown(header: list[str], rows: list[list[str]]) -> str:
    """The summary as a markdown table (newline-terminated)."""
    return markdown_table(header, rows) + "\n"


def csv(header: list[str], rows: list[list[str]]) -> str:
    """The summary as quoted CSV (newline-terminated)."""
    return "\n".join(",".join(f'"{c}"' for c in r) for r in [header, *rows]) + "\n"
