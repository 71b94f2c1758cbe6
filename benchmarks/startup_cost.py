#!/usr/bin/env python3
"""What a ``train.py`` process spends outside its run: imports, the device's start, the exit.

Each probe is a few lines of Python run in a fresh interpreter, ``--repeats`` times, one after
the other: a bare interpreter, then each import that ``train.py`` makes on its way to the run
(JAX, its backend and first operation, MuJoCo MJX, flax, optax, orbax, matplotlib, the package's
own run chain), then ``train.py --help``. The child prints the host's clock as its last act; the
parent times the whole process, so the JSON has per probe the median wall clock, the median of
the part after that last print (the interpreter's exit: a started GPU backend tears down its
context here) and the median above the bare interpreter's. Imports cached by an earlier probe
stay in the OS's file cache, as they would for a user's second run; the first probe warms it.

    python benchmarks/startup_cost.py --json startup.json
    python benchmarks/startup_cost.py --repeats 5 --probe "jax backend" --probe "train.py's modules"
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# name -> the child's code (a train.py process makes these imports in this order)
PROBES = {
    "python": "pass",
    "numpy": "import numpy",
    "jax import": "import jax",
    "jax backend": "import jax; jax.devices()",
    "jax first op": "import jax, jax.numpy as jnp; jnp.zeros(1).block_until_ready()",
    "mujoco.mjx": "import mujoco.mjx",
    "flax": "import flax.linen",
    "optax": "import optax",
    "orbax": "import orbax.checkpoint",
    "matplotlib": "import matplotlib.figure, matplotlib.backends.backend_agg",
    "train.py's modules": "import snntd3_jax.cli.train, snntd3_jax.training.run_dir",
    "train.py's modules and backend": "import snntd3_jax.cli.train, snntd3_jax.training.run_dir, jax; jax.devices()",
    # the same with the device's start in a thread while the modules import: what overlapping them would save
    "train.py's modules, backend in a thread": (
        "import threading, jax; t = threading.Thread(target=jax.devices); t.start(); "
        "import snntd3_jax.cli.train, snntd3_jax.training.run_dir; t.join()"),
    # and with the device's first compiled computation, in turn and in the thread (train.py's start_backend)
    "train.py's modules, backend, first op": (
        "import snntd3_jax.cli.train, snntd3_jax.training.run_dir, jax; "
        "jax.block_until_ready(jax.jit(lambda x: x + 1)(jax.device_put(0.0)))"),
    "train.py's modules, backend and first op in a thread": (
        "import threading, jax; t = threading.Thread(target=lambda: jax.block_until_ready(jax.jit(lambda x: x + 1)"
        "(jax.device_put(0.0)))); t.start(); import snntd3_jax.cli.train, snntd3_jax.training.run_dir; t.join()"),
}
HELP = "train.py --help"  # the script itself, its imports and argparse, then exit


def _child_env() -> dict[str, str]:
    path = os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)
    return {**os.environ, "PYTHONPATH": path}


def time_once(code: str | None) -> dict[str, float]:
    """One fresh interpreter: its wall clock and the part after its last line (the exit)."""
    if code is None:
        cmd = [sys.executable, str(ROOT / "train.py"), "--help"]
    else:
        cmd = [sys.executable, "-c", f"{code}\nimport time; print(repr(time.time()), flush=True)"]
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=_child_env(), capture_output=True, text=True, timeout=600)
    ended = time.time()
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()
        raise RuntimeError(f"{' '.join(cmd[1:])[:80]}: exit code {proc.returncode}: {tail[-1] if tail else ''}")
    out = {"wall_s": wall}
    if code is not None:
        out["exit_s"] = max(0.0, ended - float(proc.stdout.strip().splitlines()[-1]))
    return out


def measure(names: list[str], repeats: int) -> list[dict]:
    """Per probe: the median (and least) wall clock, the median exit and the median above a bare interpreter."""
    rows = []
    for name in names:
        code = None if name == HELP else PROBES[name]
        try:
            times = [time_once(code) for _ in range(repeats)]
        except (RuntimeError, subprocess.TimeoutExpired) as err:
            rows.append({"probe": name, "error": str(err)[:300]})
            print(f"  {name}: {rows[-1]['error']}", flush=True)
            continue
        walls = [t["wall_s"] for t in times]
        row = {"probe": name, "code": code or "python train.py --help", "repeats": repeats,
               "wall_s": statistics.median(walls), "wall_min_s": min(walls)}
        if code is not None:
            row["exit_s"] = statistics.median(t["exit_s"] for t in times)
        rows.append(row)
        print(f"  {name}: {row['wall_s']:.2f} s", flush=True)
    bare = next((r["wall_s"] for r in rows if r["probe"] == "python" and "wall_s" in r), None)
    for row in rows:
        if bare is not None and "wall_s" in row:
            row["above_python_s"] = row["wall_s"] - bare
    return rows


def render_markdown(data: dict) -> str:
    from benchmarks._tables import fixed, markdown_table

    rows = []
    for r in data["rows"]:
        if "error" in r:
            rows.append([r["probe"], None, None, None, None, f"failed: {r['error']}"])
            continue
        rows.append([r["probe"], fixed(r["wall_s"], ".2f", " s"), fixed(r.get("above_python_s"), ".2f", " s"),
                     fixed(r.get("exit_s"), ".2f", " s"), fixed(r["wall_min_s"], ".2f", " s"), f"`{r['code']}`"])
    table = markdown_table(["probe", "process, median", "above a bare interpreter", "of it, the exit", "least",
                            "what the process runs"], rows, "lrrrrl")
    return table + f"\n\nMedian of {data.get('repeats', '?')} fresh processes per probe, one after the other."


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--probe", action="append", choices=[*PROBES, HELP], default=None, metavar="NAME",
                        help=f"repeatable; default all: {', '.join([*PROBES, HELP])}")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    if str(ROOT) not in sys.path:  # run as a script: the table renderer is in the benchmarks package
        sys.path.insert(0, str(ROOT))
    names = args.probe or [*PROBES, HELP]
    if "python" not in names:
        names = ["python", *names]  # the reference every other probe is read against
    from benchmarks._tables import show_and_save

    result = {"repeats": args.repeats, "rows": measure(names, args.repeats)}
    show_and_save(result, render_markdown, args.json)
    return result


if __name__ == "__main__":
    main()
