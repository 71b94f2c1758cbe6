#!/usr/bin/env python3
"""Compile time of the training programs (init, chunk, evaluation), per lever, cold and warm.

A lever is a set of XLA flags and/or config options (``LEVERS`` below: the loops traced as
scans instead of unrolled copies, one shared trace of the env step, XLA's autotuning levels,
Triton GEMMs off, and the last two together). Each variant
runs in its own process with ``XLA_FLAGS`` set and an empty persistent cache directory
(cold), so that a flag this XLA does not know (it aborts the process) costs that variant
only: its row says so. With ``--warm`` the same process is started a second time on the
cache the first one filled (what a user sees on the second ``train.py`` of the same config).

Each program of ``snntd3_jax.training.driver.training_programs`` (what ``train.py`` compiles) is timed
in three stages, one after another: tracing (Python: ``jax.jit(f).trace``), lowering to
StableHLO (``.lower()``) and XLA's compilation (``.compile()``; on a warm start, a cache
read). ``train.py`` compiles the three programs concurrently, so its compile time is below
the sum. Beside the compile figures each process times the compiled chunk (median of
``--repeats`` calls after one untimed call) and one evaluation, so that a lever that compiles
faster but runs slower is visible: the table's run-time cost is against the first variant.

With ``--concurrent`` the variants compile at the same time (one process each, enough cores
on a GPU host, no memory preallocation); their timed calls still run one at a time (a file
lock), but XLA's autotuning, which times kernels on the GPU while compiling, then shares
the GPU: compare such compile figures with each other, not with sequential ones.

    python benchmarks/compile_time.py --lever all --warm --json compile.json             # a GPU host
    python benchmarks/compile_time.py --lever default --lever loops_scan \\
        --set num_envs=4,hidden=16,batch_size=16,buffer_size=256,iters_per_chunk=4,eval_episodes=4,episode_length=20
    python benchmarks/compile_time.py --variant "mine=--xla_gpu_autotune_level=2|time_loop=scan"
"""

from __future__ import annotations

import argparse
import dataclasses
import fcntl
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _tables import fixed, markdown_table, show_and_save, si3

SCAN_LOOPS = {"delay_loop": "scan", "time_loop": "scan"}
# name: (XLA flags, TrainConfig overrides)
LEVERS = {
    "default": ("", {}),
    "delay_scan": ("", {"delay_loop": "scan"}),
    "time_scan": ("", {"time_loop": "scan"}),
    "loops_scan": ("", SCAN_LOOPS),
    "shared_step": ("", {"share_env_step": True}),
    "loops_scan_shared_step": ("", {**SCAN_LOOPS, "share_env_step": True}),
    "autotune_0": ("--xla_gpu_autotune_level=0", {}),
    "autotune_1": ("--xla_gpu_autotune_level=1", {}),
    "no_triton_gemm": ("--xla_gpu_enable_triton_gemm=false", {}),
    "autotune_1_no_triton_gemm": ("--xla_gpu_autotune_level=1 --xla_gpu_enable_triton_gemm=false", {}),
    "scan_shared_autotune_0": ("--xla_gpu_autotune_level=0", {**SCAN_LOOPS, "share_env_step": True}),
    # the networks' matmuls in TF32 (the physics stays float32), with and without Triton GEMMs
    "tf32": ("", {"network_precision": "default"}),
    "tf32_no_triton_gemm": ("--xla_gpu_enable_triton_gemm=false", {"network_precision": "default"}),
}
PROGRAMS = ("init", "chunk", "evaluate")


def parse_overrides(text: str) -> dict:
    """``"num_envs=4,time_loop=scan"`` -> typed TrainConfig overrides (one-line SystemExit if bad)."""
    from snntd3_jax.config import TrainConfig

    types = {f.name: (f.type if isinstance(f.type, str) else f.type.__name__) for f in dataclasses.fields(TrainConfig)}
    cast = {"int": int, "float": float, "str": str, "bool": lambda v: v.lower() in ("1", "true", "yes", "on")}
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key not in types:
            raise SystemExit(f"bad config override {item!r}: expected key=value with a TrainConfig field")
        try:
            out[key] = cast[types[key]](value)
        except ValueError:
            raise SystemExit(f"bad value in {item!r}: {key} takes {types[key]} values") from None
    return out


def worker(args: argparse.Namespace) -> dict:
    """Runs in the child process: trace, lower and compile each program, then time the chunk."""
    import jax
    import numpy as np

    from snntd3_jax.training import runtime
    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training.driver import training_programs
    from snntd3_jax.training.trainer import make_train

    runtime.configure("highest", compilation_cache=args.cache_dir)
    config = TrainConfig.of(**{"num_envs": args.num_envs, "actor": args.actor, **json.loads(args.overrides)})
    trainer = make_train(config)
    hp = config.hyperparams()
    key = jax.random.PRNGKey(0)
    row: dict = {"trace_s": {}, "lower_s": {}, "compile_s": {}, "config": json.loads(args.overrides)}
    compiled = {}
    total_start = time.perf_counter()
    for name, (fn, fn_args, donate) in training_programs(trainer, key, hp).items():  # what train.py compiles
        start = time.perf_counter()
        traced = jax.jit(fn, donate_argnums=(0,) if donate else ()).trace(*fn_args)
        row["trace_s"][name] = time.perf_counter() - start
        start = time.perf_counter()
        lowered = traced.lower()
        row["lower_s"][name] = time.perf_counter() - start
        start = time.perf_counter()
        compiled[name] = lowered.compile()
        row["compile_s"][name] = time.perf_counter() - start
    row["total_s"] = time.perf_counter() - total_start
    print(f"[{args.name}] compiled in {row['total_s']:.1f}s {row['compile_s']}", file=sys.stderr, flush=True)
    with open(args.lock, "a") as lock:  # one timing on the device at a time
        fcntl.flock(lock, fcntl.LOCK_EX)
        state = compiled["init"](key, hp)
        state, _ = compiled["chunk"](state, hp)  # untimed: finishes the warm-up and loads the program
        times = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            state, metrics = compiled["chunk"](state, hp)
            jax.block_until_ready(metrics)
            times.append(time.perf_counter() - start)
        jax.block_until_ready(compiled["evaluate"](state.learner.actor_params, key))  # untimed
        start = time.perf_counter()
        jax.block_until_ready(compiled["evaluate"](state.learner.actor_params, key))
        row["evaluate_run_s"] = time.perf_counter() - start
        fcntl.flock(lock, fcntl.LOCK_UN)
    row["chunk_s"] = float(np.median(times))
    row["env_steps_per_s"] = config.program.iters_per_chunk * config.env.num_envs / row["chunk_s"]
    row["finite"] = bool(metrics.finite)
    row["device"] = jax.devices()[0].device_kind
    return row


def spawn(name: str, flags: str, overrides: dict, cache_dir: str, lock: str, args: argparse.Namespace) -> subprocess.Popen:
    env = dict(os.environ)
    env["XLA_FLAGS"] = " ".join(x for x in (os.environ.get("XLA_FLAGS", ""), flags) if x)
    root = str(Path(__file__).resolve().parents[1])  # the checkout's code, not another installed copy
    env["PYTHONPATH"] = os.pathsep.join(x for x in (root, os.environ.get("PYTHONPATH", "")) if x)
    if args.concurrent:  # several processes on one GPU: none may take JAX's default 75% of its memory
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    cmd = [sys.executable, __file__, "--worker", "--name", name, "--cache-dir", cache_dir, "--lock", lock,
           "--num-envs", str(args.num_envs), "--actor", args.actor, "--repeats", str(args.repeats),
           "--overrides", json.dumps(overrides)]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def collect(proc: subprocess.Popen, name: str, flags: str, phase: str) -> dict:
    out, err = proc.communicate()
    sys.stderr.write("".join(line + "\n" for line in err.splitlines() if line.startswith("[")))
    lines = [line for line in out.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        last = [line for line in err.strip().splitlines() if line.strip()]
        reason = last[-1][:200] if last else ""
        return {"variant": name, "flags": flags, "phase": phase, "error": f"exit code {proc.returncode}: {reason}"}
    return {"variant": name, "flags": flags, "phase": phase, **json.loads(lines[-1])}


def variants_from_args(args: argparse.Namespace, parser: argparse.ArgumentParser) -> list[tuple[str, str, dict]]:
    base = parse_overrides(args.set)
    variants = []
    levers = list(LEVERS) if "all" in (args.lever or []) else (args.lever or [])
    for name in levers:
        if name not in LEVERS:
            parser.error(f"unknown lever {name!r}: choose from all, {', '.join(LEVERS)}")
        flags, overrides = LEVERS[name]
        variants.append((name, flags, {**base, **overrides}))
    for item in args.variant or []:
        name, sep, rest = item.partition("=")
        if not sep or not name:
            parser.error(f"--variant wants NAME=FLAGS[|key=value,...], got {item!r}")
        flags, _, overrides = rest.partition("|")
        variants.append((name, flags.strip(), {**base, **parse_overrides(overrides)}))
    if not variants:
        variants.append(("default", "", base))
    names = [v[0] for v in variants]
    if len(set(names)) != len(names):
        parser.error(f"variant names must differ: {names}")
    return variants


def render_markdown(data: dict) -> str:
    """One row per (variant, cache): tracing, lowering and XLA compile per program, the chunk's
    run time and its cost against the first variant of the same phase (older files lack some
    columns; those print as -)."""
    reference = {}
    for r in data["rows"]:
        if "error" not in r and r.get("chunk_s"):
            reference.setdefault(r["phase"], r["chunk_s"])
    rows = []
    for r in data["rows"]:
        if "error" in r:
            rows.append([r["variant"], r["phase"], r["error"]] + [None] * 9)
            continue
        c = r.get("compile_s") or {}
        trace, lower = r.get("trace_s"), r.get("lower_s")
        ref = reference.get(r["phase"])
        cost = None if not (ref and r.get("chunk_s")) else f"{(r['chunk_s'] / ref - 1) * 100:+.1f}%"
        rows.append([r["variant"], r["phase"], fixed(sum(trace.values()) if trace else None),
                     fixed(sum(lower.values()) if lower else None), fixed(c.get("init")), fixed(c.get("chunk")),
                     fixed(c.get("evaluate")), fixed(r.get("total_s"), ".1f", " s"), fixed(r.get("chunk_s"), ".3f", " s"),
                     cost, fixed(r.get("evaluate_run_s"), ".3f", " s"), si3(r.get("env_steps_per_s"))])
    return markdown_table(["variant", "cache", "trace s", "lower s", "XLA init s", "XLA chunk s", "XLA evaluation s",
                           "total", "chunk run", "run-time cost", "evaluation run", "env steps/s"], rows, "llrrrrrrrrrr")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--lever", action="append", default=None, metavar="NAME",
                        help=f"a named lever (repeatable): all, {', '.join(LEVERS)}")
    parser.add_argument("--variant", action="append", default=None, metavar="NAME=FLAGS[|key=value,...]",
                        help="a name, the XLA_FLAGS to add and optional TrainConfig overrides (repeatable)")
    parser.add_argument("--set", default="", metavar="key=value,...", help="TrainConfig overrides for every variant")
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
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args)), flush=True)
        return {}

    variants = variants_from_args(args, parser)
    root = Path(tempfile.mkdtemp(prefix="snntd3_compile_"))
    lock = str(root / "device.lock")
    caches = {name: str(root / f"cache_{name}") for name, _, _ in variants}
    rows = []
    for phase in (["cold", "warm"] if args.warm else ["cold"]):
        if args.concurrent:
            procs = [(spawn(n, f, o, caches[n], lock, args), n, f) for n, f, o in variants]
            rows += [collect(p, n, f, phase) for p, n, f in procs]
        else:
            for n, f, o in variants:
                rows.append(collect(spawn(n, f, o, caches[n], lock, args), n, f, phase))
        for row in rows[-len(variants):]:
            print(json.dumps(row), flush=True)
    results = {"actor": args.actor, "num_envs": args.num_envs, "concurrent": args.concurrent, "rows": rows,
               "xla_flags_env": os.environ.get("XLA_FLAGS", "")}
    print(f"\n{args.actor} actor, {args.num_envs} envs, compile in {'concurrent' if args.concurrent else 'sequential'} processes")
    show_and_save(results, render_markdown, args.json)
    return results


if __name__ == "__main__":
    main()
