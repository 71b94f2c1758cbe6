#!/usr/bin/env python3
"""How long the training loop's thread is held up while a TensorBoard writer opens on another.

    python benchmarks/writer_stall.py --writer own torch [--seconds 8] [--json writer_stall.json]

``train.py`` opens its TensorBoard writer on a background thread as training starts, so that a
slow import does not delay the first chunk. A thread still shares the interpreter: while an
import holds it (loading a large extension module such as libtorch), the loop's thread cannot
start the next compiled call. This measures that: the main thread calls a tiny jitted function
back to back for ``--seconds`` while, from 0.5 s on, another thread opens a writer and writes one
scalar; each writer runs in a fresh process. Reported per writer: how long the writer took to
open (or to fail, as torch's writer does after importing torch where TensorBoard is missing),
the longest single call, and the seconds spent in calls longer than 10 ms (a call here takes
microseconds, so those are waits). ``own`` is ``snntd3_jax.training.tfevents.EventWriter``;
``torch`` is ``torch.utils.tensorboard.SummaryWriter``, which the runs used before 2026-12-24
where torch was installed; ``tensorboardx`` is ``tensorboardX.SummaryWriter``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks._tables import markdown_table, show_and_save

WRITERS = ("own", "torch", "tensorboardx")
LONG_CALL_S = 0.010


def _open_writer(which: str, folder: str):
    if which == "own":
        from snntd3_jax.training.tfevents import EventWriter

        return EventWriter(folder)
    module = "torch.utils.tensorboard" if which == "torch" else "tensorboardX"
    return __import__(module, fromlist=["SummaryWriter"]).SummaryWriter(folder)


def measure(which: str, seconds: float) -> dict:
    """In this process: the main thread's calls while another thread opens ``which``."""
    import threading

    import jax
    import jax.numpy as jnp

    step = jax.jit(lambda x: x * 1.0001 + 1.0)
    x = jnp.ones((256,))
    step(x).block_until_ready()
    opened: dict = {}

    def open_and_write(folder: str) -> None:
        begin = time.perf_counter()
        try:
            writer = _open_writer(which, folder)
            writer.add_scalar("held_rate", 0.5, 1)
            writer.close()
        except Exception as error:  # not installed (torch without tensorboard: after torch's import): reported
            opened["error"] = f"{type(error).__name__}: {error}"
        opened["s"] = time.perf_counter() - begin

    calls, thread = [], None
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            if thread is None and time.perf_counter() - start > 0.5:
                thread = threading.Thread(target=open_and_write, args=(folder,))
                thread.start()
            begin = time.perf_counter()
            x = step(x)
            x.block_until_ready()
            calls.append(time.perf_counter() - begin)
        thread.join()
    long = [c for c in calls if c > LONG_CALL_S]
    return {"writer": which, "open_s": opened.get("s"), "error": opened.get("error"), "calls": len(calls),
            "longest_call_s": max(calls), "long_calls": len(long), "long_calls_s": sum(long)}


def render_markdown(data: dict) -> str:
    rows = [[r["writer"], f"{r['open_s']:.2f} s" + (f" (failed: {r['error']})" if r["error"] else ""), f"{r['calls']:,}",
             f"{1e3 * r['longest_call_s']:.0f} ms", r["long_calls"], f"{r['long_calls_s']:.2f} s"] for r in data["rows"]]
    return markdown_table(["writer", "opened in", "calls", "longest call", f"calls over {1e3 * LONG_CALL_S:.0f} ms",
                           "in those calls"], rows, align="llrrrr")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--writer", nargs="+", choices=WRITERS, default=["own", "torch"])
    parser.add_argument("--seconds", type=float, default=8.0, help="seconds of calls per writer (default 8)")
    parser.add_argument("--repeats", type=int, default=1, help="processes per writer, alternating (default 1)")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--child", choices=WRITERS, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.seconds <= 0.5:
        parser.error("--seconds must be more than 0.5 (the writer opens at 0.5 s)")
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    if args.child:
        print(json.dumps(measure(args.child, args.seconds)))
        return {}
    rows = []
    for _ in range(args.repeats):
        for which in args.writer:
            done = subprocess.run([sys.executable, __file__, "--child", which, "--seconds", str(args.seconds)],
                                  capture_output=True, text=True, check=True)
            rows.append(json.loads(done.stdout.strip().splitlines()[-1]))
    data = {"seconds": args.seconds, "rows": rows}
    show_and_save(data, render_markdown, args.json)
    return data


if __name__ == "__main__":
    main()
