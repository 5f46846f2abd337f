"""Markdown output shared by the report, the sweep summary and the cost table."""

from __future__ import annotations

from pathlib import Path


def thousands(n: int) -> str:
    """An integer with its thousands apart, as the README writes them: '19 260'."""
    return f"{int(n):,}".replace(",", " ")


def markdown_table(header: list[str], rows: list[list], align: str | None = None) -> str:
    """A GitHub markdown table; cells are written with ``str`` (no trailing newline).
    ``align``: one letter per column, 'l' (default) or 'r' (right-aligned numbers)."""
    rule = {"l": "---|", "r": "---:|"}
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "".join(rule[a] for a in align or "l" * len(header)),
    ]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


class Markdown:
    """Accumulates report.md blocks; links are relative to ``out_dir``."""

    def __init__(self, out_dir: Path):
        self.out_dir = out_dir
        self.blocks: list[str] = []

    def heading(self, level: int, text: str) -> None:
        self.blocks.append("#" * level + " " + text)

    def text(self, text: str) -> None:
        self.blocks.append(text)

    def table(self, header: list[str], rows: list[list]) -> None:
        self.blocks.append(markdown_table(header, rows))

    def image(self, alt: str, file: str) -> None:
        self.blocks.append(f"![{alt}]({file})")

    def link(self, text: str, file: str) -> None:
        self.blocks.append(f"[{text}]({file})")

    def write(self, name: str) -> Path:
        path = self.out_dir / name
        path.write_text("\n\n".join(self.blocks) + "\n")
        return path
