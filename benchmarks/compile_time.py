#!/usr/bin/env python3
"""Compile time of the training programs (init, chunk, evaluation), per lever, cold and warm.

A lever is a set of XLA flags and/or config options (``LEVERS`` below: the loops traced as
scans instead of unrolled copies, one shared trace of the env step, XLA's autotuning levels,
Triton GEMMs on or off, LLVM's compile of each program split over threads, the chunk as
host-loop pieces). For a host-loop chunk the XLA chunk column is the longest of its three
pieces' compiles (they compile at the same time; each is kept in the row), and its trace and
lowering are theirs summed. Each variant
runs in its own process with ``XLA_FLAGS`` set and an empty persistent cache directory
(cold), so that a flag this XLA does not know (it aborts the process) costs that variant
only: its row says so. With ``--warm`` the same process is started a second time on the
cache the first one filled (what a user sees on the second ``train.py`` of the same config).

Each process compiles the programs as ``train.py`` does
(``snntd3_jax.training.programs.compile_programs``: chunk, evaluation and init, each traced
and lowered in turn while the ones before it compile in threads); the total is that call's
wall clock. Each program's three stages are read from the durations JAX reports for them
(``jax.monitoring``): tracing, lowering to StableHLO and XLA's compilation (on a warm start, a
cache read), the last measured while the other programs compile beside it, so the three XLA
figures can add up to more than the total. Beside the compile figures each process runs the
compiled chunk through the product's run driver (median of ``--repeats`` calls after one
untimed call) and times one evaluation, so that a lever that compiles faster but runs slower
is visible: the table's run-time cost is against the first variant, and the line under the
table names the fastest cold compile whose chunk runs within 5% of the default's.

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

from benchmarks._tables import fixed, markdown_table, show_and_save, si3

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
    "triton_gemm": ("", {"triton_gemm": True}),  # XLA's Triton GEMMs on, against the defaults' off
    "autotune_1_no_triton_gemm": ("--xla_gpu_autotune_level=1 --xla_gpu_enable_triton_gemm=false", {}),
    "scan_shared_autotune_0": ("--xla_gpu_autotune_level=0", {**SCAN_LOOPS, "share_env_step": True}),
    # XLA's LLVM compile of a program split over threads: a flag of jaxlib 0.10's XLA that jaxlib 0.11.2's
    # CUDA build no longer knows (its process aborts at start; the row says so)
    "llvm_parallel": ("--xla_gpu_enable_llvm_module_compilation_parallelism=true", {}),
    # the networks' matmuls in TF32 (the physics stays float32), with and without Triton GEMMs
    "tf32": ("", {"network_precision": "default"}),
    "tf32_no_triton_gemm": ("--xla_gpu_enable_triton_gemm=false", {"network_precision": "default"}),
    # the chunk as two programs per iteration that the host calls in turn, compiled at the same time
    # (the default on one GPU since 2026-12-24), and as one scanned program (the default before)
    "host_loop": ("", {"chunk_loop": "host"}),
    "scan_loop": ("", {"chunk_loop": "scan"}),
}


def parse_overrides(text: str) -> dict:
    """``"num_envs=4,time_loop=scan"`` -> typed TrainConfig overrides (one-line SystemExit if bad)."""
    from snntd3_jax.config import SECTIONS

    types = {f.name: (f.type if isinstance(f.type, str) else f.type.__name__)
             for section in SECTIONS.values() for f in dataclasses.fields(section)}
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


class CompileEvents:
    """The tracing, lowering and XLA-compile durations JAX reports while it is entered, in order.

    ``compile_programs`` traces and lowers one program after another on the calling thread (one
    trace and one lowering event each, the trace of a program's state shape before them) and
    compiles each in a thread of its own, whose event names the lowered module.
    """

    TRACE, LOWER, COMPILE = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
                             "/jax/core/compile/backend_compile_duration")

    def __init__(self):
        import jax

        self.events: list[tuple[str, str, float]] = []
        self.active = False
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def __enter__(self) -> "CompileEvents":
        self.active = True
        return self

    def __exit__(self, *exc) -> None:
        self.active = False

    def _listen(self, event: str, duration: float, fun_name: str = "", **_) -> None:
        if self.active and event in (self.TRACE, self.LOWER, self.COMPILE):
            self.events.append((event, fun_name, duration))  # list.append is atomic: the compile threads add too

    def by_program(self, names: tuple[str, ...]) -> dict[str, dict[str, float]]:
        """``{"trace_s": {name: s}, "lower_s": ..., "compile_s": ...}`` for ``names``, in the order they were lowered."""
        stages = {"trace_s": {}, "lower_s": {}, "compile_s": {}}
        modules, last_trace = {}, None
        lowered = iter(names)
        for event, fun_name, seconds in self.events:
            if event == self.TRACE:
                last_trace = seconds  # a program's own trace is the last one before its lowering
            elif event == self.LOWER:
                name = next(lowered)
                stages["trace_s"][name], stages["lower_s"][name] = last_trace, seconds
                modules.setdefault(fun_name, []).append(name)
        for event, fun_name, seconds in self.events:
            if event == self.COMPILE and modules.get(fun_name):
                stages["compile_s"][modules[fun_name].pop(0)] = seconds
        return stages


def _time_runs(config, programs, key, hp, repeats: int, lock: str) -> dict:
    """The chunk's median run time (through the run driver) and one evaluation's, with the device to itself."""
    import jax

    from benchmarks.chunk_timing import ChunkTimer, time_chunks

    with open(lock, "a") as handle:  # one timing on the device at a time
        fcntl.flock(handle, fcntl.LOCK_EX)
        timer = ChunkTimer(repeats, untimed=1)  # the untimed one finishes the warm-up and loads the program
        finished = time_chunks(programs, programs.init(key, hp), config, hp, timer)
        params = finished.state.learner.actor_params
        jax.block_until_ready(programs.evaluate(params, key, hp))  # untimed
        start = time.perf_counter()
        jax.block_until_ready(programs.evaluate(params, key, hp))
        evaluate_s = time.perf_counter() - start
        fcntl.flock(handle, fcntl.LOCK_UN)
    return {"chunk_s": timer.median_s, "evaluate_run_s": evaluate_s, "finite": timer.finite,
            "env_steps_per_s": config.program.iters_per_chunk * config.env.num_envs / timer.median_s}


def worker(args: argparse.Namespace) -> dict:
    """Runs in the child process: compile the programs as train.py does, then time the chunk and an evaluation."""
    import jax

    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training import runtime
    from snntd3_jax.training.host_loop import PIECES
    from snntd3_jax.training.programs import BackgroundProgram, OneDevice, compile_programs, program_names
    from snntd3_jax.training.trainer import make_train

    config = TrainConfig.of(**{"num_envs": args.num_envs, "actor": args.actor, **json.loads(args.overrides)})
    # as train.py configures a run of this config (a lever's own XLA flags win over triton_gemm)
    runtime.configure_for(config.program, compilation_cache=args.cache_dir)
    hp, key = config.hyperparams(), jax.random.PRNGKey(0)
    trainer = make_train(config)
    events = CompileEvents()
    with events:
        programs = compile_programs(trainer, OneDevice(), key=key, hp=hp, echo=lambda _: None)
        if isinstance(programs.evaluate, BackgroundProgram):  # its events too (its compile goes on after the total's clock stopped)
            programs.evaluate.future.result()
    stages = events.by_program(program_names(config))  # in the order they were lowered
    pieces = {name: stages["compile_s"].pop(name) for name in PIECES if name in stages["compile_s"]}
    if pieces:  # a host-loop chunk: its pieces compile at the same time, so the chunk's is the longest
        stages["compile_s"]["chunk"] = max(pieces.values())
        stages["chunk_pieces_compile_s"] = pieces
    row: dict = {**stages, "total_s": programs.compile_s, "config": json.loads(args.overrides)}
    print(f"[{args.name}] compiled in {row['total_s']:.1f}s {row['compile_s']}", file=sys.stderr, flush=True)
    row.update(_time_runs(config, programs, key, hp, args.repeats, args.lock))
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
    table = markdown_table(["variant", "cache", "trace s", "lower s", "XLA init s", "XLA chunk s", "XLA evaluation s",
                            "total", "chunk run", "run-time cost", "evaluation run", "env steps/s"], rows, "llrrrrrrrrrr")
    best = fastest_cheap_lever(data)
    if best is None:
        return table
    lever, timed = best
    return table + (f"\n\nFastest cold compile whose chunk runs within 5% of the first variant's (run times of the "
                    f"{timed} rows): {lever['variant']}, {lever['total_s']:.1f} s.")


def fastest_cheap_lever(data: dict, allowed: float = 0.05) -> tuple[dict, str] | None:
    """The cold row of shortest total compile whose chunk runs at most ``allowed`` slower than the first
    variant's, and the phase whose run times decided it; None without such rows.

    The run times are the warm rows' where the file has them: with --concurrent a cold row's chunk is
    timed while slower variants may still autotune on the same GPU, and the warm rows are all timed
    after their short compiles.
    """
    ok = [r for r in data["rows"] if "error" not in r and r.get("chunk_s") and "total_s" in r]
    timed = "warm" if any(r["phase"] == "warm" for r in ok) else "cold"
    chunk = {r["variant"]: r["chunk_s"] for r in ok if r["phase"] == timed}
    if not chunk:
        return None
    limit = (1 + allowed) * next(iter(chunk.values()))
    cheap = [r for r in ok if r["phase"] == "cold" and chunk.get(r["variant"], float("inf")) <= limit]
    return (min(cheap, key=lambda r: r["total_s"]), timed) if cheap else None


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
