"""Markdown for readers: numbers formatted once, tables whose cells cannot break the table.

Every report (a run's, a comparison's, a sweep's, the benchmark's) writes its tables and numbers
with these, so a value reads the same wherever it appears.
"""

from __future__ import annotations

import math
from typing import Any, Iterable


def fmt(value: Any) -> str:
    """Numbers for a reader: 4 significant digits, None/NaN as '—'."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def cell(value: Any) -> str:
    """A value as one markdown table cell: formatted, its ``|`` escaped (once: give plain text)."""
    return fmt(value).replace("|", "\\|")


def table(header: Iterable[str], rows: Iterable[Iterable[Any]]) -> str:
    """A markdown table; header and cells are plain text (every ``|`` is escaped here)."""
    header = list(header)
    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)
