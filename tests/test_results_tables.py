"""The checked-in tables under ``results/`` regenerate from their records with the
scripts that wrote them (``benchmarks.variants_table``, ``benchmarks.other_envs_figure``,
``benchmarks.sto_ablation``, ``benchmarks.authors_protocol_tables``), imported as
modules. No training: they read JSON only."""

from __future__ import annotations

import shutil
from pathlib import Path

from benchmarks import authors_protocol_tables, other_envs_figure, sto_ablation, variants_table

RESULTS = Path(__file__).parents[1] / "results"


def test_the_variants_table_regenerates():
    folder = RESULTS / "variants" / "cpu-180k"
    assert variants_table.table(folder) == (folder / "table.md").read_text()


def test_the_other_envs_table_regenerates():
    folder = RESULTS / "other-envs" / "inverted_pendulum-cpu"
    table = other_envs_figure.table(*other_envs_figure.load(folder))
    assert table == (folder / "table.md").read_text()


def test_the_sto_ablation_tables_regenerate(tmp_path):
    """From the sweep points under their plain folder names (each point's values come
    from its config.json), byte for byte."""
    findings = tmp_path / "findings"
    shutil.copytree(RESULTS / "findings", findings)
    shutil.copytree(RESULTS / "paper-grid" / "td3", tmp_path / "paper-grid" / "td3")
    for name in ("sto_ablation.csv", "sto_ablation_b128.csv", "sto_ablation.png"):
        (findings / name).unlink()
    sto_ablation.main([str(findings)])
    for name in ("sto_ablation.csv", "sto_ablation_b128.csv"):
        assert (findings / name).read_bytes() == (RESULTS / "findings" / name).read_bytes()
    assert (findings / "sto_ablation.png").stat().st_size > 0


def test_the_authors_protocol_tables_regenerate():
    folder = authors_protocol_tables.FOLDER
    for name, text in authors_protocol_tables.tables(folder).items():
        assert (folder / "tables" / name).read_text() == text, name
