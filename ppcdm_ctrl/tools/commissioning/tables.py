"""Plain-text tables for the commissioning commands' output."""

from __future__ import annotations

from collections.abc import Sequence


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """Columns left-aligned, as wide as their widest cell, separated by two spaces."""
    widths = [len(h) for h in header]
    for row in rows:
        for k, cell in enumerate(row):
            widths[k] = max(widths[k], len(cell))
    lines = [
        "  ".join(cell.ljust(widths[k]) for k, cell in enumerate(line)).rstrip()
        for line in (header, *rows)
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def hex32(value: int | None) -> str:
    """``0x0000ABCD``, or ``-`` for an unknown value."""
    return "-" if value is None else f"0x{value:08X}"
