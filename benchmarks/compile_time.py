#!/usr/bin/env python3
"""Compile time of the training programs (init, chunk, evaluation), cold and warm, per XLA flag set.

Each variant runs in its own process with ``XLA_FLAGS`` set and an empty persistent cache
directory (cold); with ``--warm`` the same process is started a second time on the cache the
first one filled (warm: what a user sees on the second ``train.py`` of the same config).
The programs are those of ``snntd3_jax.loop.training_programs`` (what ``train.py`` compiles),
compiled one after another so that each has its own figure. Each process also times the
compiled chunk (median of ``--repeats`` calls after one untimed call), so that a flag that
compiles faster but runs slower is visible.

With ``--concurrent`` the variants compile at the same time (one process each, enough cores
on a GPU host); their chunk timings still run one at a time (a file lock), so the GPU is
never shared while timed.

    python benchmarks/compile_time.py --variant default= --variant no_autotune=--xla_gpu_autotune_level=0 --warm
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _tables import fixed, markdown_table, show_and_save, si3


def worker(args: argparse.Namespace) -> dict:
    """Runs in the child process: lower and compile each program, then time the chunk."""
    import jax
    import numpy as np

    from snntd3_jax import runtime
    from snntd3_jax.config import TrainConfig
    from snntd3_jax.loop import training_programs
    from snntd3_jax.trainer import make_train

    runtime.configure("highest", compilation_cache=args.cache_dir)
    config = TrainConfig(num_envs=args.num_envs, actor=args.actor)
    trainer = make_train(config)
    hp = config.hyperparams()
    key = jax.random.PRNGKey(0)
    row: dict = {"lower_s": {}, "compile_s": {}}
    compiled = {}
    total_start = time.perf_counter()
    for name, (fn, fn_args, donate) in training_programs(trainer, key, hp).items():  # what train.py compiles
        start = time.perf_counter()
        lowered = jax.jit(fn, donate_argnums=(0,) if donate else ()).lower(*fn_args)
        row["lower_s"][name] = time.perf_counter() - start
        start = time.perf_counter()
        compiled[name] = lowered.compile()
        row["compile_s"][name] = time.perf_counter() - start
    row["total_s"] = time.perf_counter() - total_start
    print(f"[{args.name}] compiled in {row['total_s']:.1f}s {row['compile_s']}", file=sys.stderr, flush=True)
    with open(args.lock, "a") as lock:  # one timing on the GPU at a time
        fcntl.flock(lock, fcntl.LOCK_EX)
        state = compiled["init"](key, hp)
        state, _ = compiled["chunk"](state, hp)  # untimed: finishes the warm-up and loads the program
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            state, metrics = compiled["chunk"](state, hp)
            jax.block_until_ready(metrics)
            times.append(time.perf_counter() - start)
        fcntl.flock(lock, fcntl.LOCK_UN)
    row["chunk_s"] = float(np.median(times))
    row["env_steps_per_s"] = config.iters_per_chunk * config.num_envs / row["chunk_s"]
    row["finite"] = bool(metrics.finite)
    row["device"] = jax.devices()[0].device_kind
    return row


def spawn(name: str, flags: str, cache_dir: str, lock: str, args: argparse.Namespace) -> subprocess.Popen:
    env = dict(os.environ)
    env["XLA_FLAGS"] = " ".join(x for x in (os.environ.get("XLA_FLAGS", ""), flags) if x)
    cmd = [sys.executable, __file__, "--worker", "--name", name, "--cache-dir", cache_dir, "--lock", lock,
           "--num-envs", str(args.num_envs), "--actor", args.actor, "--repeats", str(args.repeats)]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)


def collect(proc: subprocess.Popen, name: str, flags: str, phase: str) -> dict:
    out, _ = proc.communicate()
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        return {"variant": name, "flags": flags, "phase": phase, "error": f"exit code {proc.returncode}"}
    return {"variant": name, "flags": flags, "phase": phase, **json.loads(lines[-1])}


def render_markdown(data: dict) -> str:
    """One row per (variant, cache): compile time per program, their total, the chunk's run time."""
    rows = []
    for r in data["rows"]:
        if "error" in r:
            rows.append([r["variant"], r["phase"], r["error"], None, None, None, None, None])
            continue
        c = r.get("compile_s") or {}
        rows.append([r["variant"], r["phase"], fixed(c.get("init")), fixed(c.get("chunk")), fixed(c.get("evaluate")),
                     fixed(r.get("total_s"), ".1f", " s"), fixed(r.get("chunk_s"), ".3f", " s"),
                     si3(r.get("env_steps_per_s"))])
    return markdown_table(["variant", "cache", "init s", "chunk s", "evaluation s", "total (lower + compile)",
                           "chunk run", "env steps/s"], rows, "llrrrrrr")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variant", action="append", default=None, metavar="NAME=FLAGS",
                        help="a name and the XLA_FLAGS to add (repeatable; default: one variant with no flags)")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--actor", default="snn", choices=["snn", "mlp"])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--warm", action="store_true", help="also a second start on the filled cache")
    parser.add_argument("--concurrent", action="store_true", help="compile the variants at the same time")
    parser.add_argument("--json", default=None)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--name", default="default", help=argparse.SUPPRESS)
    parser.add_argument("--cache-dir", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--lock", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args)), flush=True)
        return

    variants = []
    for item in args.variant or ["default="]:
        name, sep, flags = item.partition("=")
        if not sep or not name:
            parser.error(f"--variant wants NAME=FLAGS, got {item!r}")
        variants.append((name, flags))
    root = Path(tempfile.mkdtemp(prefix="snntd3_compile_"))
    lock = str(root / "gpu.lock")
    caches = {name: str(root / f"cache_{name}") for name, _ in variants}
    rows = []
    phases = ["cold", "warm"] if args.warm else ["cold"]
    for phase in phases:
        if args.concurrent:
            procs = [(spawn(n, f, caches[n], lock, args), n, f) for n, f in variants]
            rows += [collect(p, n, f, phase) for p, n, f in procs]
        else:
            for n, f in variants:
                rows.append(collect(spawn(n, f, caches[n], lock, args), n, f, phase))
        for row in rows[-len(variants):]:
            print(json.dumps(row), flush=True)

    results = {"actor": args.actor, "num_envs": args.num_envs, "concurrent": args.concurrent, "rows": rows}
    print(f"\n{args.actor} actor, {args.num_envs} envs, compile in {'concurrent' if args.concurrent else 'sequential'} processes")
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
