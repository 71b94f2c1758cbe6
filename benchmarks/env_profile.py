#!/usr/bin/env python3
"""Where one env step's GPU time goes: a profiler trace of the env rollout, summarised.

Traces one warm call of the rollout that benchmarks/env_throughput.py times (the full
``Reacher3D.step`` vmapped over N envs inside ``lax.scan``), then reads the trace's
``*.trace.json.gz`` and prints, per env step: wall time, kernels launched, summed kernel
time (the rest of the wall time is launch gaps and host round trips), memcpys, and the
kernels that take the most time. ``--variant`` takes option sets of benchmarks/env_options.py.
The compiled HLO goes beside the trace (``hlo.txt``), with its while and conditional ops
counted.

    python benchmarks/env_profile.py --envs 256 --steps 50 --out /tmp/profile --variant "" --variant iter=1
"""

from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import time
from pathlib import Path

import jax

from benchmarks._tables import fixed, markdown_table
from benchmarks.env_options import make_env, parse_options
from benchmarks.env_throughput import rollout_fn


def summarise(trace_dir: Path, steps: int, wall_s: float, top: int) -> dict:
    """Kernel and memcpy figures per env step from the newest trace.json.gz under trace_dir."""
    path = max(trace_dir.rglob("*.trace.json.gz"), key=lambda p: p.stat().st_mtime)
    with gzip.open(path, "rt") as f:
        events = json.load(f)["traceEvents"]
    names = {e["pid"]: e["args"]["name"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"}
    device = {pid for pid, name in names.items() if "/device:" in name and "CPU" not in name}
    threads = {(e["pid"], e["tid"]): e["args"]["name"] for e in events
               if e.get("ph") == "M" and e.get("name") == "thread_name" and e.get("pid") in device}
    # A GPU's trace has derived lines (XLA Modules, XLA Ops, Steps) beside its streams: count the streams.
    streams = {k for k, name in threads.items() if "stream" in name.lower()} or set(threads)
    lines = collections.Counter()
    kernels = collections.Counter()
    kernel_us = collections.Counter()
    memcpy = collections.Counter()
    for e in events:
        if e.get("ph") != "X" or e.get("pid") not in device:
            continue
        lines[threads.get((e["pid"], e.get("tid")), "?")] += 1
        if (e["pid"], e.get("tid")) not in streams:
            continue
        name = e.get("name", "")
        if "memcpy" in name.lower() or "memset" in name.lower():
            memcpy[name.split(" ")[0]] += 1
            continue
        kernels[name] += 1
        kernel_us[name] += float(e.get("dur", 0.0))
    total_us = sum(kernel_us.values())
    per_step = {
        "trace": str(path),
        "wall_us_per_step": wall_s * 1e6 / steps,
        "kernels_per_step": sum(kernels.values()) / steps,
        "kernel_us_per_step": total_us / steps,
        "memcpy_per_step": {k: v / steps for k, v in memcpy.items()},
        "device_lines_events": dict(lines),
        "top_kernels": [
            {"name": n[:120], "calls_per_step": kernels[n] / steps, "us_per_step": kernel_us[n] / steps}
            for n, _ in kernel_us.most_common(top)
        ],
    }
    return per_step


def render_markdown(data: dict) -> str:
    """Per variant: kernels launched, kernel time and wall time per env step, HLO loops (run_all.py's env_profile.json)."""
    rows = [[r["variant"] if r["variant"] == "env as shipped" else f"`{r['variant']}`", f"{r['num_envs']:,}",
             fixed(r.get("kernels_per_step"), ".0f"), fixed(r.get("kernel_us_per_step"), ".0f", " us"),
             fixed(r.get("wall_us_per_step"), ".0f", " us"),
             None if r.get("hlo_while") is None else f"{r['hlo_while']} / {r['hlo_conditional']}"] for r in data["rows"]]
    return markdown_table(["variant", "envs", "kernels per step", "kernel time per step", "wall time per step (traced)",
                           "HLO while / conditional"], rows, "lrrrrr")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--variant", action="append", default=None, metavar="KEY=VALUE,...")
    parser.add_argument("--top", type=int, default=15)
    parser.add_argument("--out", required=True, help="folder for traces, hlo.txt and summary.json")
    args = parser.parse_args()
    jax.config.update("jax_default_matmul_precision", "highest")
    out = Path(args.out)
    results = []
    for i, spec in enumerate(args.variant or [""]):
        env = make_env(parse_options(spec))
        state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), args.envs))
        key = jax.random.PRNGKey(1)
        fn = jax.jit(rollout_fn(env, args.envs, args.steps), donate_argnums=0).lower(state, key).compile()
        hlo = fn.as_text()
        folder = out / f"variant{i}"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "hlo.txt").write_text(hlo)
        for _ in range(2):  # warm up
            state, _ = jax.block_until_ready(fn(state, key))
        with jax.profiler.trace(str(folder / "trace")):
            start = time.perf_counter()
            state, _ = jax.block_until_ready(fn(state, key))
            wall = time.perf_counter() - start
        row = summarise(folder / "trace", args.steps, wall, args.top)
        row.update(variant=spec or "env as shipped", num_envs=args.envs, device=jax.devices()[0].device_kind,
                   hlo_while=len(re.findall(r" while\(", hlo)), hlo_conditional=len(re.findall(r" conditional\(", hlo)))
        results.append(row)
        print(f"\n== {row['variant']} ({args.envs} envs, {row['device']}): {row['wall_us_per_step']:.1f} us/step wall, "
              f"{row['kernels_per_step']:.1f} kernels/step, {row['kernel_us_per_step']:.1f} us/step in kernels, "
              f"memcpy/step {row['memcpy_per_step']}, HLO while {row['hlo_while']} conditional {row['hlo_conditional']}")
        for k in row["top_kernels"]:
            print(f"  {k['us_per_step']:8.2f} us  {k['calls_per_step']:6.2f}x  {k['name']}")
    (out / "summary.json").write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
