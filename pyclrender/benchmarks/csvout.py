"""Benchmark tables: CSV written atomically, and a fixed-width table for the terminal."""
from __future__ import annotations

import csv
import io
import os
from typing import Sequence

from ..imageio.atomic import atomic_path


def write_csv(path, rows: Sequence[dict], columns: Sequence[str]) -> None:
    """Rows (dicts) as CSV with exactly ``columns``; floats to 6 significant digits. A row with a
    key outside ``columns`` is a bug in the caller and raises ValueError (nothing is written)."""
    for r in rows:
        extra = set(r) - set(columns)
        if extra:
            raise ValueError(f"write_csv {path}: row has keys not among the columns: {sorted(extra)}")
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(columns))
            w.writeheader()
            for r in rows:
                w.writerow({k: _fmt(r.get(k, "")) for k in columns})


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def format_table(rows: Sequence[dict], columns: Sequence[str]) -> str:
    cells = [[str(_fmt(r.get(c, ""))) for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    out = io.StringIO()
    out.write("  ".join(c.ljust(w) for c, w in zip(columns, widths)).rstrip() + "\n")
    for row in cells:
        out.write("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() + "\n")
    return out.getvalue()


def ensure_dir(path) -> str:
    os.makedirs(path, exist_ok=True)
    return str(path)
