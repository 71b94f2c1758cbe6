#!/usr/bin/env python3
"""How much training time a run lost to chunks slower than its typical one, read from log.csv.

    python benchmarks/slow_chunks.py RUN [RUN ...] [--first 20] [--json slow_chunks.json]

Every chunk of a run does the same work (the same compiled program, the same env steps), so
its seconds should be alike. For each run directory this takes each chunk's seconds from its
log row (its env steps over its ``env_steps_per_s``), the median chunk, and sums what each
chunk took beyond the median: over the first ``--first`` chunks (where threads beside the loop
start: the evaluation's compile, the writers) and over the whole run. What that time went to,
the log cannot say; comparing runs that differ in one thing can.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

from benchmarks._tables import markdown_table, show_and_save


def chunk_seconds(log_csv: Path) -> list[float]:
    """Each logged chunk's seconds: its env steps (the difference of the cumulative counts) over its rate."""
    with open(log_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    out, before = [], 0.0
    for row in rows:
        steps, rate = float(row["env_steps"]), float(row["env_steps_per_s"])
        if rate > 0:
            out.append((steps - before) / rate)
        before = steps
    return out


def slow_time(seconds: list[float], first: int = 20) -> dict[str, float]:
    """The median chunk and the seconds beyond it, summed over the first ``first`` chunks and over all."""
    if not seconds:
        raise ValueError("no chunks logged")
    median = statistics.median(seconds)
    beyond = [max(0.0, s - median) for s in seconds]
    return {"chunks": len(seconds), "median_chunk_s": median, "train_s": sum(seconds),
            "slow_first_s": sum(beyond[:first]), "slow_total_s": sum(beyond)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run directories (each with log.csv)")
    parser.add_argument("--first", type=int, default=20, help="the chunks counted as the start (default 20)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.first < 1:
        parser.error("--first must be at least 1")
    missing = [str(run) for run in args.runs if not (run / "log.csv").is_file()]
    if missing:
        parser.error(f"no log.csv in {', '.join(missing)}")
    rows = [{"run": str(run), **slow_time(chunk_seconds(run / "log.csv"), args.first)} for run in args.runs]
    data = {"first": args.first, "rows": rows}
    show_and_save(data, render_markdown, args.json)
    return data


def render_markdown(data: dict) -> str:
    first = data["first"]
    return markdown_table(
        ["run", "chunks", "median chunk", f"beyond it, first {first} chunks", "beyond it, whole run", "training"],
        [[r["run"], r["chunks"], f"{r['median_chunk_s']:.3f} s", f"{r['slow_first_s']:.1f} s",
          f"{r['slow_total_s']:.1f} s ({100 * r['slow_total_s'] / r['train_s']:.0f}%)", f"{r['train_s']:.1f} s"]
         for r in data["rows"]],
        align="lrrrrr")


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
