"""The one table printer of ``quadatt bench`` (aligned text, one row per measurement)."""
from __future__ import annotations

import math
import sys


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e5):
            return f"{v:.2e}"
        return f"{v:.4g}"
    return str(v)


def print_rows(rows: list[dict], file=None) -> None:
    """Aligned text table of benchmark rows (with a section column if the rows have one)."""
    file = file or sys.stdout
    cols = ("name", "value", "unit", "baseline", "ratio", "target", "ok")
    if any("section" in r for r in rows):
        cols = ("section",) + cols
    table = [cols] + [tuple(_fmt(r.get(c)) for c in cols) for r in rows]
    width = [max(len(line[i]) for line in table) for i in range(len(cols))]
    for j, line in enumerate(table):
        left = 2 if cols[0] == "section" else 1  # text columns, left-aligned
        cells = [line[i].ljust(width[i]) for i in range(left)] + \
            [line[i].rjust(width[i]) for i in range(left, len(cols))]
        print("  ".join(cells), file=file)
        if j == 0:
            print("  ".join("-" * w for w in width), file=file)
