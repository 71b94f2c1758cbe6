"""Markdown tables and number formats shared by the benchmark scripts and run_all.py.

Every script that prints a table renders it with ``markdown_table`` from the same JSON it
writes, so what a script prints, ``run_all.py``'s ``results.md`` and the blocks of
the pages under benchmarks/pages/ are one rendering of one file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Iterable, Sequence

MISSING = "-"


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence], align: str = "", drop_empty: bool = True) -> str:
    """A markdown table; ``align`` has one letter a column, ``l`` (default) or ``r``.

    A cell of None prints as ``-``; with ``drop_empty`` a column whose cells are all None
    is left out (a figure the data does not hold, such as a column an older run lacks).
    """
    rows = [list(r) for r in rows]
    width = len(headers)
    if any(len(r) != width for r in rows):
        raise ValueError(f"every row needs {width} cells")
    keep = [i for i in range(width) if not drop_empty or not rows or any(r[i] is not None for r in rows)]
    align = align.ljust(width, "l")
    lines = ["| " + " | ".join(headers[i] for i in keep) + " |",
             "| " + " | ".join("---:" if align[i] == "r" else "---" for i in keep) + " |"]
    lines += ["| " + " | ".join(MISSING if r[i] is None else str(r[i]) for i in keep) + " |" for r in rows]
    return "\n".join(lines)


def show_and_save(results: dict, render: Callable[[dict], str], path: str | Path | None) -> None:
    """Prints ``render(results)`` and, with a path, writes ``results`` there as JSON (what run_all.py reads)."""
    print(render(results), flush=True)
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(results, indent=2) + "\n")


def si3(x: float | None, unit: str = "") -> str | None:
    """Three significant figures with a k or M suffix: 80.2k, 315k, 1.19M, 0.458M (with unit M)."""
    if x is None:
        return None
    x = float(f"{x:.3g}")  # round first, so that 999,960 is 1.00M and not 1.00e+03k
    if unit == "M" or (not unit and abs(x) >= 1e6):
        return f"{x / 1e6:#.3g}".rstrip(".") + "M"
    if abs(x) >= 1e3:
        return f"{x / 1e3:#.3g}".rstrip(".") + "k"
    return f"{x:#.3g}".rstrip(".")


def mega(x: float | None) -> str | None:
    """Env steps/s in millions: 0.74M, 9.78M, 35.0M (two decimals below 10M, one above; 1.85k below 0.1M)."""
    if x is None:
        return None
    if x < 1e5:
        return si3(x)
    return f"{x / 1e6:.1f}M" if x >= 1e7 else f"{x / 1e6:.2f}M"


def fixed(x: float | None, spec: str = ".1f", suffix: str = "") -> str | None:
    """``format(x, spec) + suffix``, None for a missing figure."""
    return None if x is None else format(x, spec) + suffix


def ratio(x: float | None, spec: str = ".1f") -> str | None:
    """A ratio as ``10.6x``."""
    return fixed(x, spec, "x")


def sci(x: float | None) -> str | None:
    """A small difference as ``7.9e-7``."""
    if x is None:
        return None
    return "0" if x == 0 else f"{x:.1e}".replace("e-0", "e-").replace("e+0", "e+")
