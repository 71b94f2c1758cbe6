#!/usr/bin/env python3
"""Time to 0.95 reached and held of a few training recipes, each a fresh ``train.py`` process.

Each candidate is ``python train.py --stop-success 0.95 --time-budget-s B`` plus its own
options (``CANDIDATES``: today's defaults, then the pieces of the FastTD3 recipe added one at
a time; see snntd3_jax/config.py), run one after another, each with an empty compilation
cache (``--cache cold``, the default: what a first run sees) or one cache shared by all
(``--cache warm``: run the list twice to see warm starts). Per candidate and seed the JSON
records the process's wall clock from start to exit, the compile time, the training and
evaluation seconds, the env steps, and the first evaluation at which the lower of the
reached and held rates was >= 0.95 (in-run wall clock and env steps then), read from the
run's summary.json.

    python benchmarks/recipe_probe.py --time-budget 60 --json recipe.json          # all candidates, seed 0
    python benchmarks/recipe_probe.py --candidate default --candidate n3_1024 --seeds 0 1 2
    python benchmarks/recipe_probe.py --list
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the defaults before 2026-12 (snntd3_jax/config.py PRESETS), stopping at the first 0.95 as those runs did
_DESIGN = ["--preset", "design", "--stop-success", "0.95"]
_MANY_ENVS = _DESIGN + ["--num-envs", "1024", "--batch-size", "4096", "--updates-per-iter", "4", "--iters-per-chunk", "100",
                        "--n-step", "3"]
_NOISE = ["--exploration-noise-min", "0.001", "--exploration-noise-max", "0.4"]
_CRITIC = ["--critic-widths", "512,512", "--critic-layer-norm", "true"]
_TF32 = ["--network-precision", "default"]
CANDIDATES = {
    "default": [],  # today's defaults, the README's command (the fast recipe since 2026-12; it scores the
    # target actor since 2026-12-24, so `default` rows of earlier dates scored the online one; 2
    # updates per iteration since 2026-12-25, so earlier `default` rows ran 4, today's `replays16`)
    "default_256": ["--num-envs", "256"],  # the design's env count: the defaults scale the batch, updates and chunk
    # the defaults before 2026-12 at the README's command of then (--num-envs 256); the tables
    # up to 2026-12-19 call it `default`
    "design": _DESIGN,
    # 1,024 envs, 4x the batch, half the updates per iteration (16 replays per transition
    # instead of 32), 3-step returns; chunks of 100 iterations keep evaluations ~0.1M steps apart
    "n3_1024": _MANY_ENVS,
    "n3_1024_noise": _MANY_ENVS + _NOISE,  # + per-env stds in [0.001, 0.4] (FastTD3's range)
    "n3_1024_noise_ln512": _MANY_ENVS + _NOISE + _CRITIC,  # + a 512-wide layer-norm critic
    "n3_1024_noise_ln512_norm": _MANY_ENVS + _NOISE + _CRITIC + ["--obs-normalization", "true"],
    "n3_1024_noise_c51": _MANY_ENVS + _NOISE + ["--critic-atoms", "101"],  # + FastTD3's distributional critic
    # the recipe compiled without XLA's Triton GEMMs: 44% off a cold compile, +5.9% chunk time
    # (benchmarks/results/compile_levers.json); does the whole run gain?
    "n3_1024_noise_no_triton": _MANY_ENVS + _NOISE,
    # the networks' matmuls on TF32 tensor cores (the physics stays float32): the updates are most
    # of an iteration (benchmarks/pages/throughput.md), and their GEMMs run in float32 without tensor cores today
    "n3_1024_noise_tf32": _MANY_ENVS + _NOISE + _TF32,
    "n3_1024_noise_tf32_no_triton": _MANY_ENVS + _NOISE + _TF32,
    # the last one through train.py's own options, as a user would type it, stopping only when
    # two evaluations on 1,000 fresh targets each reach 0.96 (a first 0.95 holds 0.93-0.95 on
    # new targets); checkpoints by time (every 60 s). The defaults since 2026-12
    "fast": _MANY_ENVS + _NOISE + _TF32 + ["--triton-gemm", "false", "--stop-success", "0.96", "--stop-confirm", "true"],
    # the defaults with the chunk as two programs per iteration, compiled at the same time (what
    # `default` does on one GPU since 2026-12-24), and as one scanned program (`default` before)
    "host_loop": ["--chunk-loop", "host"],
    "scan_loop": ["--chunk-loop", "scan"],
    "scan_loop_256": ["--num-envs", "256", "--chunk-loop", "scan"],  # `default_256`'s baseline, the same way
    # the learner, for the training's seconds (the updates bound them): each transition replayed
    # 8 times instead of 16, by half the updates per iteration or by twice the envs per update;
    # and the same 16 replays in half the updates of twice the batch (fewer, larger kernels)
    "replays8": ["--updates-per-iter", "2"],  # the defaults since 2026-12-25
    "replays16": ["--updates-per-iter", "4"],  # the defaults until 2026-12-25
    "envs2048": ["--num-envs", "2048", "--batch-size", "4096", "--updates-per-iter", "4"],
    "batch8192": ["--batch-size", "8192", "--updates-per-iter", "2"],
    # the networks' matmuls on bfloat16 operands with float32 sums, instead of TF32, at 16 replays
    # (the defaults of its one run, 2026-12-25: slower per env step) and at 8
    "bf16": ["--updates-per-iter", "4", "--network-precision", "bfloat16"],
    "replays8_bf16": ["--updates-per-iter", "2", "--network-precision", "bfloat16"],
}
# XLA_FLAGS added to a candidate's process (appended to any the caller set)
_NO_TRITON = "--xla_gpu_enable_triton_gemm=false"
CANDIDATE_XLA_FLAGS = {"n3_1024_noise_no_triton": _NO_TRITON, "n3_1024_noise_tf32_no_triton": _NO_TRITON}


def run_one(name: str, options: list[str], seed: int, budget: float, out: Path, cache_dir: Path) -> dict:
    run_dir = out / f"{name}_seed{seed}"
    cmd = [sys.executable, str(ROOT / "train.py"), *options, "--seed", str(seed),
           "--time-budget-s", str(budget), "--out", str(run_dir), "--overwrite"]
    env = dict(os.environ, SNNTD3_CACHE_DIR=str(cache_dir))
    xla_flags = " ".join(x for x in (os.environ.get("XLA_FLAGS", ""), CANDIDATE_XLA_FLAGS.get(name, "")) if x)
    if xla_flags:
        env["XLA_FLAGS"] = xla_flags
    env["PYTHONPATH"] = os.pathsep.join(x for x in (str(ROOT), os.environ.get("PYTHONPATH", "")) if x)
    print(f"[{name} seed {seed}] {shlex.join(cmd[1:])}", flush=True)
    start, launched = time.perf_counter(), time.time()
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    exited = time.time()
    row = {"candidate": name, "seed": seed, "options": options, "xla_flags": xla_flags, "returncode": proc.returncode,
           "process_wall_s": time.perf_counter() - start}
    summary_path = run_dir / "summary.json"
    if proc.returncode != 0 or not summary_path.is_file():
        tail = [line for line in (proc.stderr or proc.stdout).strip().splitlines() if line.strip()]
        row["error"] = tail[-1][:300] if tail else f"exit code {proc.returncode}"
        return row
    s = json.loads(summary_path.read_text())
    first = s.get("first_success")
    row.update(compile_s=s["compile_s"], train_s=s["train_s"], eval_s=s["eval_s"], run_wall_s=s["wall_s"],
               **{name: s[name] for name in ("setup_s", "init_s", "write_s", "eval_compile_s", "prepare_s", "hooks_s",
                                                 "hooks_s_each", "unclocked_s") if name in s},
               env_steps=s["env_steps"], device=s["device"], last_eval=s["last_eval"],
               # outside the run: imports, the device's start and the checks before it; the plot and exit after
               **({"before_run_s": s["started_unix"] - launched, "after_run_s": exited - s["ended_unix"]}
                  if "started_unix" in s else {}),
               reached_095=first is not None,
               first_095_run_wall_s=first["wall_s"] if first else None,
               first_095_env_steps=first["env_steps"] if first else None,
               first_095_train_s=first["train_s"] if first else None)
    return row


def _rest_of_run(row: dict) -> str:
    """The run's wall clock that is not compile, training or evaluation, with its parts where the
    run's summary gave them."""
    rest = row["run_wall_s"] - row["compile_s"] - row["train_s"] - row["eval_s"]
    if "setup_s" not in row:
        return f"{rest:.1f} s"
    parts = f"{row['setup_s']:.1f}, {row['init_s']:.1f}, {row['write_s']:.1f}"
    if row.get("unclocked_s") is not None:  # runs since the programs' preparation and the hooks were clocked
        parts += f"; {row['prepare_s']:.1f}, {row['hooks_s']:.1f}, {row['unclocked_s']:.1f}"
    return f"{rest:.1f} s ({parts})"


def _outside_run(row: dict) -> str:
    """The process's wall clock outside the run's own, with the parts before and after it where the
    run's summary gave its span on the host's clock."""
    outside = f"{row['process_wall_s'] - row['run_wall_s']:.1f} s"
    return outside + (f" ({row['before_run_s']:.1f}, {row['after_run_s']:.1f})" if "before_run_s" in row else "")


def label(row: dict) -> str:
    """The row's candidate, with the options its run had beyond the candidate's own (``--extra``)."""
    own = CANDIDATES.get(row["candidate"])
    options = row.get("options") or []
    extra = options[len(own):] if own is not None and options[: len(own)] == own else []
    return row["candidate"] + (f" + `{shlex.join(extra)}`" if extra else "")


def render_markdown(data: dict) -> str:
    """One row per candidate and seed: process wall clock, compile, training, and when 0.95 came."""
    from benchmarks._tables import markdown_table

    rows = []
    for r in data["rows"]:
        if "error" in r:
            rows.append([label(r), r["seed"], r.get("cache", "cold"), f"{r['process_wall_s']:.0f} s",
                         f"failed: {r['error']}", None, None, None, None, None, None, None, None])
            continue
        last = r["last_eval"] or {}
        at = f"**{r['first_095_run_wall_s']:.0f} s**" if r["reached_095"] else f"not in {data['time_budget_s']:.0f} s of training"
        rows.append([label(r), r["seed"], r.get("cache", "cold"), f"{r['process_wall_s']:.0f} s", f"{r['compile_s']:.0f} s",
                     f"{r['train_s']:.0f} s", at, f"{r['first_095_env_steps'] / 1e6:.2f}M" if r["reached_095"] else None,
                     f"{r['env_steps'] / 1e6:.2f}M",
                     f"{last.get('reached_rate', float('nan')):.3f} / {last.get('held_rate', float('nan')):.3f}",
                     f"{r['eval_s']:.1f} s", _rest_of_run(r), _outside_run(r)])
    header = ["candidate", "seed", "cache", "process wall, start to exit", "compile", "training", "0.95 at (run wall)",
              "env steps then", "env steps at exit", "last evaluation reached / held", "evaluations",
              "rest of the run (setup, init, writes; preparing the programs, hooks, unclocked)", "outside the run (before, after)"]
    align = "lrlrrrrrrlrrr"
    if any("host" in r for r in data["rows"]):  # rows gathered on several hosts say which
        header.insert(0, "host")
        rows = [[r.get("host")] + row for r, row in zip(data["rows"], rows)]
        align = "r" + align
    return markdown_table(header, rows, align=align)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--candidate", action="append", default=None, metavar="NAME", help="repeatable; default: all")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--time-budget", type=float, default=75.0, help="seconds of training per run (compile and evaluations excluded)")
    parser.add_argument("--cache", choices=["cold", "warm"], default="cold")
    parser.add_argument("--cache-dir", type=Path, default=None,
                        help="--cache warm: the shared cache (default a new empty folder); one that earlier runs "
                        "filled makes every run a warm start")
    parser.add_argument("--out", type=Path, default=None, help="run directories (default: a temporary folder)")
    parser.add_argument("--extra", default="", help="train.py options added to every candidate, e.g. '--eval-episodes 500' or, for a lone flag, "
                        "--extra=--executable-cache")
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if str(ROOT) not in sys.path:  # run as a script: the table renderer is in the benchmarks package
        sys.path.insert(0, str(ROOT))
    if args.list:
        for name, options in CANDIDATES.items():
            flags = f"XLA_FLAGS={CANDIDATE_XLA_FLAGS[name]} " if name in CANDIDATE_XLA_FLAGS else ""
            print(f"{name}: {flags}{shlex.join(options)}")
        return {}
    names = args.candidate or list(CANDIDATES)
    unknown = [n for n in names if n not in CANDIDATES]
    if unknown:
        parser.error(f"unknown candidate(s) {', '.join(unknown)}: choose from {', '.join(CANDIDATES)}")
    out = args.out or Path(tempfile.mkdtemp(prefix="snntd3_recipe_"))
    if args.cache_dir is not None and args.cache != "warm":
        parser.error("--cache-dir is the shared cache of --cache warm")
    shared_cache = args.cache_dir or Path(tempfile.mkdtemp(prefix="snntd3_recipe_cache_"))
    shared_cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for seed in args.seeds:
        for name in names:
            cache = shared_cache if args.cache == "warm" else Path(tempfile.mkdtemp(prefix=f"snntd3_cache_{name}_"))
            # a candidate's first run of a warm series finds nothing of its own in an empty cache: a cold start
            warm = args.cache == "warm" and (any(r["candidate"] == name for r in rows) or args.cache_dir is not None
                                             and any(shared_cache.iterdir()))
            row = run_one(name, CANDIDATES[name] + shlex.split(args.extra), seed, args.time_budget, out, cache)
            row["cache"] = "warm" if warm else "cold"
            if "--executable-cache" in row["options"] and row["cache"] == "warm":
                row["cache"] = "warm, executable cache"
            rows.append(row)
            print(json.dumps(row), flush=True)
            if args.json:  # written as it goes: a run cut short keeps the finished rows
                Path(args.json).write_text(json.dumps({"time_budget_s": args.time_budget, "rows": rows}, indent=2))
    from benchmarks._tables import show_and_save

    result = {"time_budget_s": args.time_budget, "rows": rows}
    show_and_save(result, render_markdown, args.json)
    return result


if __name__ == "__main__":
    main()
