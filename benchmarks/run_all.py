#!/usr/bin/env python3
"""Runs the benchmarks of benchmarks/RESULTS.md and renders their tables.

Each stage runs one script of this folder (or train.py / evaluate.py) in a subprocess and
leaves one JSON file in ``--out``, stamped with its meta (date, card, CPU, versions, the
commands that ran). The tables are rendered from those files into ``--out/results.md``;
``--update-results`` also copies the new files into benchmarks/results/ and re-renders the
marked blocks of benchmarks/RESULTS.md (``<!-- rendered: NAME -->`` ... ``<!-- /rendered -->``,
NAME a file of benchmarks/results/), leaving its prose alone. Stages:

{stages}

On a CUDA host, after the README's install (plus the extras a stage names):

    python benchmarks/run_all.py --out runs/bench                       # every stage (about an hour)
    python benchmarks/run_all.py --out runs/bench --stages env throughput
    python benchmarks/run_all.py --out runs/bench --stages success --seeds 1 2 3 --update-results
    python benchmarks/run_all.py --out runs/bench --render-only         # re-render runs/bench/results.md
    python benchmarks/run_all.py --render-only --update-results         # re-render RESULTS.md from benchmarks/results/
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import importlib
import json
import os
import platform
import re
import shlex
import shutil
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / "benchmarks"
RESULTS_DIR = BENCH / "results"
RESULTS_MD = BENCH / "RESULTS.md"
CHECKPOINT = "checkpoints/reacher3d_snn"
EVAL_SEED = 12345  # fresh targets: no training seed or tuning run used it
STAGE_TIMEOUT = {"s": None}  # set from --stage-timeout-s
BLOCK = re.compile(r"(<!-- rendered: ([\w.:-]+) -->\n)(.*?)(<!-- /rendered -->)", re.DOTALL)

if str(BENCH) not in sys.path:  # the stage scripts hold their own render functions
    sys.path.insert(0, str(BENCH))
from _tables import fixed, markdown_table, mega, si3  # noqa: E402


class UsageError(Exception):
    """A mistake in the command line or in a results file: one line, exit code 2."""


# -- running ---------------------------------------------------------------------------------
def _py(script: str, *args) -> list[str]:
    return [sys.executable, str(ROOT / script), *map(str, args)]


def _shown(cmd: list[str], out: Path) -> str:
    """The command as a reader types it: ``python``, paths relative to the repository, ``DIR`` for --out."""
    text = " ".join(shlex.quote(str(c)) for c in cmd).replace(sys.executable, "python")
    return text.replace(str(out), "DIR").replace(str(ROOT) + "/", "")


def _run(cmd: list[str], out: Path, name: str, timeout: float | None = None, env: dict | None = None) -> int:
    """Runs ``cmd`` with its output teed to ``out/name.log``; records the command for the stage's meta.

    ``timeout`` (or ``--stage-timeout-s``) kills the child after that many seconds.
    """
    timeout = timeout or STAGE_TIMEOUT["s"]
    print(f"$ {_shown(cmd, out)}", flush=True)
    commands = _load(out / "commands.json") or {}
    commands.setdefault(name, []).append(_shown(cmd, out))
    (out / "commands.json").write_text(json.dumps(commands, indent=2))
    start = time.perf_counter()
    with open(out / f"{name}.log", "a") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                                env={**os.environ, **(env or {})})
        watchdog = threading.Timer(timeout, proc.kill) if timeout else None
        if watchdog:
            watchdog.start()
        try:
            for line in proc.stdout:
                log.write(line)
                log.flush()
                if not _noise(line):
                    print(f"  {line}", end="", flush=True)
            proc.wait()
        finally:
            if watchdog:
                watchdog.cancel()
            if proc.poll() is None:  # interrupted: never leave a child holding the GPU
                proc.kill()
    if proc.returncode:
        print(f"  {name}: exit code {proc.returncode} after {time.perf_counter() - start:.0f}s", flush=True)
    return proc.returncode


def _noise(line: str) -> bool:
    return "Warning" in line or line.startswith(("  warnings.warn", "W0000", "I0000"))


def _load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


# -- stages: each leaves out/<output>.json ---------------------------------------------------
def runs(script: str, *argv, name: str | None = None) -> Callable:
    """The run function of a stage that is one script: ``{json}`` in ``argv`` becomes ``out/NAME.json``.

    ``name`` is the stage's name (the default is the script's, e.g. ``benchmarks/peers.py`` -> ``peers``).
    """
    stem = name or Path(script).stem

    def run(args, out: Path) -> None:
        _run(_py(script, *(str(a).replace("{json}", str(out / f"{stem}.json")) for a in argv)), out, stem)
    return run


def run_env(args, out: Path) -> None:
    _run(_py("benchmarks/env_throughput.py", "--envs", *args.env_envs, "--skip-default-options",
             "--json", out / "env.json"), out, "env")


ENV_VARIANTS = ["iter=2,on=warmstart+sensor", "iter=2,on=sensor", "on=sensor", "", "physics=only"]


def run_env_variants(args, out: Path) -> None:
    variants = [a for v in ENV_VARIANTS for a in ("--variant", v)]
    _run(_py("benchmarks/env_variants.py", "--envs", 256, 65536, *variants, "--json", out / "env_variants.json"),
         out, "env_variants")


def run_env_solver(args, out: Path) -> None:
    _run(_py("benchmarks/env_variants.py", "--envs", 256, "--variant", "", "--variant", "solver=cg",
             "--json", out / "env_solver.json"), out, "env_solver")


def run_env_linalg(args, out: Path) -> None:
    _run(_py("benchmarks/env_variants.py", "--envs", 256, 4096, "--variant", "linalg=library", "--variant", "linalg=unrolled",
             "--json", out / "env_linalg.json"), out, "env_linalg")


def run_env_profile(args, out: Path) -> None:
    _run(_py("benchmarks/env_profile.py", "--envs", 256, "--steps", 50, "--out", out / "profile",
             "--variant", ENV_VARIANTS[0], "--variant", ""), out, "env_profile")
    rows = _load(out / "profile" / "summary.json")
    if rows is not None:
        (out / "env_profile.json").write_text(json.dumps({"rows": rows}, indent=2))


def run_throughput(args, out: Path) -> None:
    _run(_py("benchmarks/train_throughput.py", "--envs", *args.throughput_envs, "--actors", "snn", "mlp",
             "--iters-per-chunk", args.iters_per_chunk, "--json", out / "throughput.json"), out, "throughput")


def _compile_name(args) -> str:
    return args.compile_name or ("compile_concurrent" if args.compile_concurrent else "compile")


def run_compile(args, out: Path) -> None:
    levers = [w for lever in args.compile_levers for w in ("--lever", lever)]
    name = _compile_name(args)  # the sequential and the concurrent compiles are two files
    concurrent = ["--concurrent"] if args.compile_concurrent else []
    _run(_py("benchmarks/compile_time.py", "--warm", *concurrent, "--num-envs", args.num_envs, *levers,
             "--json", out / f"{name}.json"), out, name)


def _cache_state() -> str:
    """Whether train.py will find its persistent compile cache filled (warm) or not (cold)."""
    path = Path(os.environ.get("SNNTD3_CACHE_DIR") or Path.home() / ".cache" / "snntd3_jax" / "xla")
    return "warm" if path.is_dir() and any(path.iterdir()) else "cold"


def _train(args, out: Path, seed: int, actor: str) -> None:
    run = out / "runs" / f"{actor}_seed{seed}"
    cache = _cache_state()
    _run(_py("train.py", "--num-envs", args.num_envs, "--stop-success", 0.95, "--time-budget-s", args.budget_s,
             "--eval-every", 4, "--seed", seed, "--actor", actor, "--out", run, "--overwrite", *args.train_args),
         out, "success", timeout=args.budget_s + 400)
    if run.is_dir():
        (run / "cache.txt").write_text(cache)
    collect_success(out)


def run_success(args, out: Path) -> None:
    for seed in args.seeds:
        _train(args, out, seed, "snn")


def run_mlp(args, out: Path) -> None:
    _train(args, out, args.seeds[0], "mlp")


def run_evaluate(args, out: Path) -> None:
    for run in sorted((out / "runs").glob("*_seed*")):
        if (run / "policy").exists() and not (run / "eval.json").exists():
            _run(_py("evaluate.py", "--checkpoint", run / "policy", "--episodes", args.eval_episodes, "--seed", EVAL_SEED,
                     "--json", run / "eval.json"), out, "success")
    collect_success(out)


def run_baseline(args, out: Path) -> None:
    # SB3 at its fastest setting on this host (CPU on all cores, CPU on one thread, CUDA), 30 minutes
    _run(_py("benchmarks/sb3_baseline.py", "--probe-settings", "--budget-s", f"{args.baseline_budget_s:.0f}",
             "--final-eval-episodes", args.eval_episodes, "--json", out / "baseline.json"), out, "baseline")


def run_sb3_control(args, out: Path) -> None:
    _run(_py("benchmarks/sb3_env_control.py", "--seconds", 90, "--json", out / "sb3_control.json"), out, "sb3_control")


def _scan_name(args) -> str:
    if args.scan_candidate:
        return f"scan_{args.scan_candidate}"
    return {"highest": "scan", "default": "scan_tf32"}.get(args.scan_precision, f"scan_{args.scan_precision}")


def run_scan(args, out: Path) -> None:
    name = _scan_name(args)  # the float32, the TF32 and a candidate's scans are files of their own
    # a recipe_probe.py candidate brings its own envs and precision; the defaults take this call's
    config = (["--candidate", args.scan_candidate] if args.scan_candidate
              else ["--num-envs", args.num_envs, "--network-precision", args.scan_precision])
    _run(_py("benchmarks/scan_scaling.py", "--members", *args.scan_members, *config, "--iters-per-chunk", 25,
             "--warmup-steps", 0, "--json", out / f"{name}.json"), out, name)


def run_peers(args, out: Path) -> None:
    _run(_py("benchmarks/peers.py", "--contenders", *args.peers_contenders, "--budget-s", args.peers_budget_s,
             *(["--sweep"] if args.peers_sweep else []),
             *([f"--ours-options={args.peers_ours_options}"] if args.peers_ours_options else []),
             "--json", out / "peers.json", "--plot", out / "peers.png"),
         out, "peers")


def _recipe_name(args) -> str:
    return args.recipe_name or "recipe"


def run_recipe(args, out: Path) -> None:
    name = _recipe_name(args)
    _run(_py("benchmarks/recipe_probe.py", *[w for c in args.recipe_candidates for w in ("--candidate", c)],
             "--seeds", *args.seeds, "--time-budget", args.recipe_budget_s, "--cache", args.recipe_cache,
             *([f"--extra={args.recipe_extra}"] if args.recipe_extra else []), "--out", out / f"{name}_runs",
             "--json", out / f"{name}.json"), out, name)  # the runs' policies stay, for evaluate.py on fresh targets


def run_sim2sim(args, out: Path) -> None:
    _run(_py("benchmarks/sim2sim.py", "--checkpoint", args.sim2sim_checkpoint, "--episodes", 1000, "--seed", 777,
             "--json", out / "sim2sim.json"), out, "sim2sim")


def run_broad(args, out: Path) -> None:
    if args.broad_dir is None or not Path(args.broad_dir).is_dir():
        print(f"  broad: skipped, no folder of BROAD trials (--broad-dir {args.broad_dir or 'DIR'})", flush=True)
        return
    _run(_py("benchmarks/imu_broad.py", args.broad_dir, "--json", out / "broad.json"), out, "broad")


def collect_success(out: Path) -> None:
    """out/success.json from the runs of the success, mlp and evaluate stages (out/runs/*)."""
    runs = []
    for run in sorted((out / "runs").glob("*_seed*")):
        summary, config = _load(run / "summary.json"), _load(run / "config.json")
        if summary is None or config is None:
            continue
        first = summary.get("first_success") or {}
        cache = (run / "cache.txt").read_text().strip() if (run / "cache.txt").exists() else None
        runs.append({
            "run": run.name, "actor": config.get("actor", "?"), "seed": config.get("seed"),
            "budget_s": config.get("time_budget_s"), "network_precision": config.get("network_precision"),
            "compile_s": summary["compile_s"], "cache": cache,
            "wall_s": first.get("wall_s"), "train_s": first.get("train_s"), "env_steps": first.get("env_steps"),
            "total_wall_s": summary["wall_s"], "total_env_steps": summary["env_steps"],
            **_train_step(run / "log.csv"),
            "curve": _curve(run / "log.csv"),
            "eval": _load(run / "eval.json"),
        })
    if runs:
        (out / "success.json").write_text(json.dumps({"runs": runs}, indent=2))


def _log_rows(path: Path) -> list[dict]:
    import csv

    try:
        with open(path) as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def _train_step(path: Path) -> dict:
    rows = _log_rows(path)
    if not rows:
        return {}
    return {"env_steps_per_s": statistics.median(float(r["env_steps_per_s"]) for r in rows),
            "updates_per_s": statistics.median(float(r["updates_per_s"]) for r in rows)}


def _curve(path: Path) -> list[dict]:
    return [{"env_steps": int(r["env_steps"]), "wall_s": float(r["wall_s"]), "train_s": float(r["train_s"]),
             "reached_rate": float(r["eval_reached_rate"]), "held_rate": float(r["eval_held_rate"])}
            for r in _log_rows(path) if r.get("eval_reached_rate")]


# -- rendering of the stages without a script of their own -----------------------------------
ACTORS = {"snn": "SAN", "mlp": "MLP"}


def _run_label(r: dict) -> str:
    label = f"{ACTORS.get(r['actor'], r['actor'])} seed {r['seed']}"
    return label + (f", {r['note']}" if r.get("note") else "")


def render_success(data: dict) -> str:
    """Wall-clock to 0.95 per run, the evaluate.py check, and the median over the SAN seeds."""
    rows = []
    for r in data["runs"]:
        ev = r.get("eval")
        reached = r["wall_s"] is not None
        budget = f" in {r['budget_s']:.0f} s of training" if r.get("budget_s") else ""
        rows.append([
            _run_label(r),
            fixed(r["compile_s"], ".1f", " s") + (f" ({r['cache']})" if r.get("cache") else ""),
            fixed(r["wall_s"], ".1f", " s") if reached else f"not reached{budget} ({r['total_wall_s']:.1f} s wall)",
            fixed(r["train_s"], ".1f", " s") if reached else None,
            f"{r['env_steps'] / 1e6:.2f}M" if reached else f"{r['total_env_steps'] / 1e6:.2f}M at the end",
            None if r.get("env_steps_per_s") is None else f"{si3(r['env_steps_per_s'])} / {r['updates_per_s']:,.0f}",
            None if not ev else f"{ev['reached_rate']:.3f} / {ev['held_rate']:.3f} / {ev['final_distance_mm_median']:.2f} mm",
        ])
    table = markdown_table(["run", "compile", "wall-clock to 0.95 (compile included)", "training time then",
                            "env steps then", "train step: env steps/s / updates/s",
                            f"evaluate.py --seed {EVAL_SEED}: reached / held / median distance"], rows, "lrrrrrl")
    seeds, median = _san_median(data)
    if len(seeds) > 1:
        reached = sum(w != float("inf") for w in seeds)
        text = "not reached" if median == float("inf") else f"{median:.1f} s"
        table += f"\n\nSAN: {reached} of {len(seeds)} seeds reached 0.95 (reached and held); median wall-clock {text}."
    return table


def _san_median(data: dict) -> tuple[list[float], float]:
    """Wall-clock to 0.95 of each SAN run (inf where not reached) and their median."""
    walls = [r["wall_s"] if r["wall_s"] is not None else float("inf") for r in data["runs"] if r["actor"] == "snn"]
    return walls, (statistics.median(walls) if walls else float("nan"))


def render_success_compile(data: dict) -> str:
    """Compile time of each run (what train.py compiles before its first step), cold or warm cache."""
    rows = [[_run_label(r), r.get("cache"), fixed(r["compile_s"], ".1f", " s")] for r in data["runs"]]
    return markdown_table(["run", "persistent cache", "compile (init + chunk + evaluation)"], rows, "llr")


def render_success_curve(data: dict, most: int = 12) -> str:
    """Reached / held on 1,000 fresh targets against env steps, one column per run (wall-clock in brackets)."""
    runs = [r for r in data["runs"] if r.get("curve")]
    steps = sorted({p["env_steps"] for r in runs for p in r["curve"]})
    if len(steps) > most:  # thin a long log to about ``most`` rows, keeping each run's last point
        last = {r["curve"][-1]["env_steps"] for r in runs}
        stride = -(-len(steps) // most)
        steps = [s for i, s in enumerate(steps) if i % stride == 0 or s in last]
    cell = {(r["run"], p["env_steps"]): p for r in runs for p in r["curve"]}
    rows = []
    for s in steps:
        row = [f"{s / 1e6:.2f}M"]
        for r in runs:
            p = cell.get((r["run"], s))
            row.append(None if p is None else f"{p['reached_rate']:.3f} / {p['held_rate']:.3f} ({p['wall_s']:.0f} s)")
        rows.append(row)
    return markdown_table(["env steps", *(_run_label(r) for r in runs)], rows, "r" + "l" * len(runs), drop_empty=False)


def render_imu(data: dict) -> str:
    """The IMU replay's figures (evaluate.py --imu ... --json)."""
    rows = [
        ("trials", str(data["trials"])),
        ("success rate (within 5 mm during the hold)", f"{data['success_rate']:.2f}"),
        ("held rate (within 5 mm over the last 0.5 s of the hold)", f"{data['held_rate']:.2f}"),
        ("tracking error over all steps, median / p95",
         f"{data['tracking_error_mm_median']:.2f} / {data['tracking_error_mm_p95']:.2f} mm"),
        ("tracking error during holds, median / p95",
         f"{data['hold_tracking_error_mm_median']:.2f} / {data['hold_tracking_error_mm_p95']:.2f} mm"),
        (f"SAN execution time per action ({data.get('policy_impl', 'numpy')}, batch 1), median / p95",
         f"{data['exec_time_ms_median']:.3f} / {data['exec_time_ms_p95']:.3f} ms"),
    ]
    return markdown_table(["", str(data.get("imu", "IMU stream"))], rows)


# -- headline figures (the summary at the top of RESULTS.md) ---------------------------------
def _row(data: dict, **match) -> dict | None:
    return next((r for r in data["rows"] if all(r.get(k) == v for k, v in match.items())), None)


def _met(ok: bool | None) -> str:
    return "-" if ok is None else ("yes" if ok else "no")


def headline_env(data: dict) -> list[tuple]:
    out, classic = [], (data.get("classic") or {}).get("steps_per_s")
    small, large = (next((r for r in data["mjx"] if r["num_envs"] == n), None) for n in (256, 65536))
    if small:
        out.append(("MJX env steps/s, 256 envs", mega(small["steps_per_s"]), ">= 1M", _met(small["steps_per_s"] >= 1e6)))
    if large:
        out.append(("MJX env steps/s, 65,536 envs", mega(large["steps_per_s"]), ">= 30M", _met(large["steps_per_s"] >= 3e7)))
        if classic and classic == classic:
            x = large["steps_per_s"] / classic
            threads = data["classic"].get("threads")
            out.append((f"MJX at 65,536 envs / classic MuJoCo on {threads} threads", f"{x:.1f}x", ">= 10x (16 cores)",
                        _met(x >= 10)))
    return out


def headline_env_linalg(data: dict) -> list[tuple]:
    """The 256-env step with the unrolled Cholesky (the env's default) against the library's."""
    unrolled, library = (_row(data, variant=f"linalg={v}", num_envs=256) for v in ("unrolled", "library"))
    if not unrolled:
        return []
    gain = f", {unrolled['steps_per_s'] / library['steps_per_s']:.2f}x the library Cholesky's {mega(library['steps_per_s'])}" if library else ""
    return [("MJX env steps/s, 256 envs, unrolled Cholesky (default)", mega(unrolled["steps_per_s"]) + gain, ">= 1M",
             _met(unrolled["steps_per_s"] >= 1e6))]


def headline_throughput(data: dict) -> list[tuple]:
    r = _row(data, actor="snn", num_envs=256)
    return [("train step, SAN, 256 envs", f"{si3(r['env_steps_per_s'])} env steps/s, {r['updates_per_s']:,.0f} updates/s",
             "-", "-")] if r else []


def headline_compile(data: dict) -> list[tuple]:
    cold, warm = (_row(data, variant="default", phase=p) for p in ("cold", "warm"))
    if not cold or "total_s" not in cold:
        return []
    value = f"{cold['total_s']:.1f} s" + (f" / {warm['total_s']:.1f} s" if warm else "")
    if data.get("concurrent"):  # compiled beside the other levers: slower than alone, so no target applies
        # A cold row's chunk is timed while slower variants may still autotune on the same GPU, so the
        # run-time cost is read from the warm rows (all timed after their short compiles) where they exist.
        timed = "warm" if warm else "cold"
        chunk = {r["variant"]: r["chunk_s"] for r in data["rows"] if r["phase"] == timed and "chunk_s" in r}
        limit = 1.05 * (warm or cold)["chunk_s"]
        cheap = [r for r in data["rows"] if r["phase"] == "cold" and "total_s" in r
                 and chunk.get(r["variant"], float("inf")) <= limit]
        best = min(cheap, key=lambda r: r["total_s"])
        return [(f"compile cold / warm, `compile_time.py --concurrent`, {data.get('num_envs', '?')} envs, default "
                 f"(fastest cold lever within 5% run time: {best['variant']}, {best['total_s']:.1f} s)", value, "-", "-")]
    ok = cold["total_s"] <= 60 and (warm is None or warm["total_s"] <= 10)
    return [(f"compile cold / warm, `compile_time.py`, {data.get('num_envs', '?')} envs", value, "<= 60 s / <= 10 s",
             _met(ok))]


def headline_success(data: dict) -> list[tuple]:
    out = []
    walls, median = _san_median(data)
    if len(walls) > 1:
        text = "not reached" if median == float("inf") else f"{median:.1f} s"
        reached = sum(w != float("inf") for w in walls)
        out.append((f"wall-clock to 0.95 reached and held, median of {len(walls)} SAN seeds",
                    f"{text} ({reached} of {len(walls)} reached)", "<= 3 min (bar 10 min)", _met(median <= 180)))
    else:
        for r in data["runs"]:
            if r["actor"] == "snn":
                text = "not reached" if r["wall_s"] is None else f"{r['wall_s']:.1f} s"
                out.append((f"wall-clock to 0.95, {_run_label(r)}", text, "<= 3 min (bar 10 min)",
                            _met(r["wall_s"] is not None and r["wall_s"] <= 180)))
    cold = [r["compile_s"] for r in data["runs"] if r.get("cache") == "cold" and r["actor"] == "snn"]
    warm = [r["compile_s"] for r in data["runs"] if r.get("cache") == "warm" and r["actor"] == "snn"]
    if cold:
        out.append(("compile, cold cache (train.py, SAN)", f"{min(cold):.1f} s", "<= 60 s", _met(min(cold) <= 60)))
    if warm:
        span = f"{min(warm):.1f}-{max(warm):.1f} s" if len(warm) > 1 else f"{warm[0]:.1f} s"
        out.append(("compile, warm cache (train.py, SAN)", span, "<= 10 s", _met(max(warm) <= 10)))
    return out


def headline_baseline(data: dict) -> list[tuple]:
    t, f = data["training"], data["final_eval"]
    hit = data.get("time_to_0.95")
    value = (f"not reached in {t['budget_s']:.0f} s (reached {f['reached_rate']:.3f} at the end)" if hit is None
             else f"{hit['train_time_s']:.0f} s")
    return [("SB3 TD3 (classic MuJoCo, CPU): time to 0.95", value, "ours >= 50x faster",
             "-" if hit is None else "see section")]


def headline_recipe(data: dict) -> list[tuple]:
    """Per candidate, the median start-to-exit wall-clock of its cold runs, then of its warm ones."""
    out = []
    kinds = (("cold", lambda cache: cache == "cold", 60), ("warm", lambda cache: cache.startswith("warm"), 30))
    for name in dict.fromkeys(r["candidate"] for r in data["rows"]):
        for kind, selects, target in kinds:
            walls = [r["process_wall_s"] if r.get("reached_095") else float("inf") for r in data["rows"]
                     if r["candidate"] == name and selects(r.get("cache", "cold"))]
            if not walls:
                continue
            median = statistics.median(walls)
            reached = sum(w != float("inf") for w in walls)
            value = ("not reached" if median == float("inf") else f"{median:.0f} s") + f" ({reached} of {len(walls)} seeds reached)"
            out.append((f"train.py to 0.95, {kind} cache, start to exit, `{name}`, median", value, f"<= {target} s, 3 seeds",
                        _met(median <= target and reached == len(walls) >= 3)))
    return out


def headline_peers(data: dict) -> list[tuple]:
    out = []
    for call in data if isinstance(data, list) else [data]:
        runs = [r for r in call["runs"] if "error" not in r]
        ours = next((r for r in runs if r["name"] == "snn"), None)
        peers = [r for r in runs if r["name"].startswith("brax")]
        if not ours or not peers:
            continue
        done = [r for r in peers if r.get("success")]
        best = min(done, key=lambda r: r["success"]["wall_s"]) if done else None
        mine = ours["success"]["wall_s"] if ours.get("success") else None
        label = importlib.import_module("peers").LABELS.get(best["name"], best["name"]) if best else "no peer"
        if mine is not None and best is not None:
            theirs = best["success"]["wall_s"]
            value = f"{mine:.0f} s / {theirs:.0f} s ({label}): " + (
                f"ours {theirs / mine:.2f}x sooner" if mine <= theirs else f"{label} {mine / theirs:.2f}x sooner")
            ok = theirs >= 5 * mine
        else:
            value = (f"{mine:.0f} s" if mine is not None else "not reached") + f" / {label} " + (
                f"{best['success']['wall_s']:.0f} s" if best else f"none in {call['budget_s']:.0f} s")
            ok = mine is not None and best is None and call["budget_s"] >= 5 * mine
        out.append((f"time to 0.95, SAN / fastest Brax peer, {call['budget_s']:.0f} s budget each, one call",
                    value, ">= 5x sooner", _met(ok)))
    return out


def headline_exec(data: dict) -> list[tuple]:
    r = next((r for r in data["rows"] if r["implementation"].startswith("numpy")), None)
    return [("SAN per action, numpy, batch 1, median", f"{r['median_ms']:.3f} ms", "<= 0.05 ms (CPU)",
             _met(r["median_ms"] <= 0.05))] if r else []


def headline_scan(data: dict) -> list[tuple]:
    out = []
    precision = (data.get("config") or {}).get("network_precision", "highest")
    one = next((r["chunk_s"] for r in data["rows"] if r["members"] == 1), None)
    for r in data["rows"]:
        if r["members"] > 1:
            x = r.get("time_vs_one_member", r["chunk_s"] / one if one else float("nan"))
            out.append((f"scan time({r['members']}) / time(1), matmuls `{precision}`", f"{x:.2f}", "<= 2.0",
                        _met(x <= 2.0)))
    return out


def headline_energy(data: dict) -> list[tuple]:
    return [("energy proxy per action, SAN / same-size MLP", f"{data['energy_ratio_snn_to_mlp']:.2f}", "-", "-")]


def headline_imu(data: dict) -> list[tuple]:
    return [(f"IMU replay, {data['trials']} holds: success at 5 mm", f"{data['success_rate']:.2f}", "-", "-")]


def headline_sim2sim(data: dict) -> list[tuple]:
    m, c, a = data["mjx"], data["classic"], data["agreement"]
    return [(f"sim-to-sim, {data['episodes']:,} identical episodes: held on MJX / classic MuJoCo, same held outcome",
             f"{m['held_rate']:.3f} / {c['held_rate']:.3f}, same in {a['held_same_rate']:.3f}", "-", "-")]


def headline_posture(data: dict) -> list[tuple]:
    """The first policy, over the elevations its elbow-up pose cannot reach: held from that pose and from rest."""
    radius_mm = 1e3 * data["success_radius_m"]
    high = {q["elevation_deg"] for q in data["poses"] if q["elbow_up_start_mm"] > radius_mm}
    first = data["rows"][0]["policy"] if data["rows"] else None
    rows = [r for r in data["rows"] if r["policy"] == first and r["elevation_deg"] in high]
    if not rows:
        return []
    held = {start: (sum(r["held"] for r in rows if r["start"] == start),
                    sum(r["episodes"] for r in rows if r["start"] == start)) for start in ("elbow_up", "rest")}
    span = f"{min(high):g}-{max(high):g} deg" if len(high) > 1 else f"{min(high):g} deg"
    return [(f"targets at {span} held, from the elbow-up posture / from rest ({first})",
             f"{held['elbow_up'][0]}/{held['elbow_up'][1]} / {held['rest'][0]}/{held['rest'][1]}", "-", "-")]


def headline_broad(data: dict) -> list[tuple]:
    means = data["decimations"].get("point", next(iter(data["decimations"].values())))["mean"]
    ref = f" (VQF {means['vqf']:.2f})" if "vqf" in means else ""
    return [("BROAD orientation error, ours, mean of trials", f"{means['kalman']:.2f} deg{ref}", "<= 2.5 deg",
             _met(means["kalman"] <= 2.5))]


# -- the registry ----------------------------------------------------------------------------
# A new stage is one entry: e.g. a script benchmarks/peers.py with --json and render_markdown(data):
#     "peers": Stage("peers.py: ...", runs("benchmarks/peers.py", "--json", "{json}"), "peers:render_markdown"),
# then a stored test file tests/data/run_all/peers.json, and a block <!-- rendered: peers --> in RESULTS.md.
@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage: ``run(args, out)`` leaves ``out/<output>.json``; ``render(data) -> markdown``.

    ``render`` and the ``views`` (other tables of the same data, named in a block as
    ``NAME:VIEW``) are functions or ``"module:function"`` of a script in benchmarks/,
    imported only when rendered. ``headline(data)`` gives (measure, value, target, met)
    rows for the summary.
    """
    about: str
    run: Callable
    render: str | Callable | None = None
    views: dict = dataclasses.field(default_factory=dict)
    headline: Callable | None = None
    output: str | Callable | None = None  # the file stem it writes (default: its name), or a function of the args
    opt_in: bool = False  # runs only when named in --stages (it takes long)


STAGES: dict[str, Stage] = {
    "env": Stage("env_throughput.py: MJX at 256 / 4,096 / 65,536 envs, classic MuJoCo on all cores", run_env,
                 "env_throughput:render_markdown", headline=headline_env),
    "env_variants": Stage("env_variants.py: the env step under the option sets of its table", run_env_variants,
                          "env_variants:render_markdown"),
    "env_solver": Stage("env_variants.py: the env step at 256 envs with MJX's CG solver instead of Newton",
                        run_env_solver, "env_variants:render_markdown"),
    "env_linalg": Stage("env_variants.py: the env step at 256 / 4,096 envs with MJX's Cholesky unrolled (the default) "
                        "and as library calls", run_env_linalg, "env_variants:render_markdown", headline=headline_env_linalg),
    "env_profile": Stage("env_profile.py: kernels per env step at 256 envs (profiler trace)", run_env_profile,
                         "env_profile:render_markdown"),
    "throughput": Stage("train_throughput.py: train step at 256 / 1,024 / 4,096 envs, SAN and MLP", run_throughput,
                        "train_throughput:render_markdown", headline=headline_throughput),
    "compile": Stage("compile_time.py --warm: cold and warm persistent-cache compile", run_compile,
                     "compile_time:render_markdown", headline=headline_compile, output=_compile_name),
    "success": Stage("train.py --stop-success 0.95 for each of --seeds (SAN)", run_success, render_success,
                     {"compile": render_success_compile, "curve": render_success_curve}, headline_success),
    "mlp": Stage("the same for the MLP actor, first seed, same budget", run_mlp, output="success"),
    "evaluate": Stage(f"evaluate.py --episodes 1000 --seed {EVAL_SEED} on every run of the two above", run_evaluate,
                      output="success"),
    "baseline": Stage("sb3_baseline.py --probe-settings: SB3 TD3 on classic MuJoCo at its fastest device and thread "
                      "setting, 30 minutes (extra: baseline; only when named, and alone on the host)", run_baseline,
                      "sb3_baseline:render_markdown", headline=headline_baseline, opt_in=True),
    "sb3_control": Stage("sb3_env_control.py: SB3 TD3's env steps/s on Reacher-v5 and on Reacher3D-v0, same host "
                         "(extra: baseline; only when named)", run_sb3_control, "sb3_env_control:render_markdown",
                         opt_in=True),
    "classic_step": Stage("classic_step.py: us per step, classic Reacher3D-v0 and gymnasium's Reacher-v5 "
                          "(gymnasium[mujoco]; SB3 layer: extra baseline)",
                          runs("benchmarks/classic_step.py", "--json", "{json}"), "classic_step:render_markdown"),
    "exec": Stage("exec_time.py: SAN per action at batch 1 (numpy, JAX CPU, JAX GPU)",
                  runs("benchmarks/exec_time.py", "--json", "{json}", name="exec"),
                  "exec_time:render_markdown", headline=headline_exec),
    "scan": Stage("scan_scaling.py: 1 / 16 / 64 members in one vmap (--scan-precision)", run_scan,
                  "scan_scaling:render_markdown", headline=headline_scan, output=_scan_name),
    "energy": Stage("energy.py: firing rates and the energy proxy of the released SAN",
                    runs("benchmarks/energy.py", "--checkpoint", CHECKPOINT, "--json", "{json}"),
                    "energy:render_markdown", headline=headline_energy),
    "imu": Stage("evaluate.py --imu synthetic: the released SAN following an IMU stream",
                 runs("evaluate.py", "--checkpoint", CHECKPOINT, "--imu", "synthetic", "--json", "{json}", name="imu"), render_imu,
                 headline=headline_imu),
    "sim2sim": Stage("sim2sim.py: the released SAN on MJX and classic MuJoCo, 1,000 identical episodes "
                     "(--sim2sim-checkpoint)", run_sim2sim, "sim2sim:render_markdown", headline=headline_sim2sim),
    "recipe": Stage("recipe_probe.py: train.py to 0.95 from a cold cache, today's defaults and the FastTD3-style "
                    "candidates (--recipe-candidates; only when named)", run_recipe, "recipe_probe:render_markdown",
                    headline=headline_recipe, opt_in=True, output=_recipe_name),
    "peers": Stage("peers.py: SAN, MLP, Brax PPO and SAC to 0.95 under one wall-clock budget each (extra: brax; "
                   "only when named)", run_peers, "peers:render_markdown", headline=headline_peers, opt_in=True),
    "posture": Stage("posture_trap.py: the released SAN on high targets from the elbow-up posture and from rest",
                     runs("benchmarks/posture_trap.py", "--checkpoint", f"release={CHECKPOINT}", "--json", "{json}",
                          name="posture"),
                     "posture_trap:render_markdown", headline=headline_posture),
    "broad": Stage("imu_broad.py: orientation error on BROAD trials (--broad-dir; extras: imu, reference)", run_broad,
                   "imu_broad:render_markdown", headline=headline_broad),
}


def _resolve(fn: str | Callable) -> Callable:
    if callable(fn):
        return fn
    module, _, name = fn.partition(":")
    return getattr(importlib.import_module(module), name)


def _stage_of(name: str, data: dict) -> Stage:
    stage = (data.get("meta") or {}).get("stage") or name
    if stage not in STAGES or STAGES[stage].render is None:
        raise UsageError(f"{name}.json: no stage {stage!r} renders it (meta.stage)")
    return STAGES[stage]


def _meta_line(meta: dict) -> str:
    parts = [("card", meta.get("card")), ("CPU", meta.get("cpu")), ("", meta.get("versions")), ("", meta.get("date"))]
    return "; ".join(f"{k} {v}".strip() for k, v in parts if v) + "."


def render_block(name: str, data: dict, view: str | None = None) -> str:
    """One file's block: its card, CPU, versions and date, the commands that ran, then its table."""
    stage = _stage_of(name, data)
    if view is not None and view not in stage.views:
        raise UsageError(f"block {name}:{view}: the stage has no view {view!r} (views: {', '.join(stage.views) or 'none'})")
    meta = data.get("meta") or {}
    body = _resolve(stage.views[view] if view else stage.render)(data)
    if view:  # a second table of the same file: its commands stand with the first
        return f"{_meta_line(meta)}\n\n{body}\n"
    commands = "".join(f"    {c}\n" for c in meta.get("commands", []))
    run_all = f"Reproduce: `{meta['reproduce']}`" + (", which runs:" if commands else ".") if meta.get("reproduce") else ""
    head = " ".join(p for p in (_meta_line(meta), run_all) if p)
    return f"{head}\n\n{commands}\n{body}\n" if commands else f"{head}\n\n{body}\n"


def load_results(folder: Path) -> dict[str, dict]:
    """Every results file of ``folder`` (``NAME.json`` with a meta block), by NAME."""
    found = {}
    for path in sorted(folder.glob("*.json")):
        data = _load(path)
        if isinstance(data, dict) and isinstance(data.get("meta"), dict):
            found[path.stem] = data
    order = list(STAGES)  # the registry's order, then the name
    rank = {name: (order.index(d["meta"]["stage"]) if d["meta"].get("stage") in order else len(order), name)
            for name, d in found.items()}
    return dict(sorted(found.items(), key=lambda item: rank[item[0]]))


def render_summary(results: dict[str, dict]) -> str:
    """The headline figures of every file, one row each, with the card, date and command."""
    rows = []
    for name, data in results.items():
        stage = _stage_of(name, data)
        meta = data["meta"]
        for measure, value, target, met in (stage.headline(data) if stage.headline else []):
            rows.append([measure, value, target, met, meta.get("card", "?"), meta.get("date", "?"),
                         f"`{meta['reproduce']}`" if meta.get("reproduce") else None])
    return markdown_table(["measure", "value", "target", "met", "card", "date", "command"], rows) + "\n"


def render_results(results: dict[str, dict]) -> str:
    """``results.md``: the summary, then every file's block."""
    parts = ["# Benchmark results", "", "## Summary", "", render_summary(results)]
    for name, data in results.items():
        parts += [f"## {name}", "", render_block(name, data)]
        for view in _stage_of(name, data).views:
            parts += [render_block(name, data, view)]
    return "\n".join(parts)


def replace_blocks(text: str, results: dict[str, dict]) -> str:
    """``text`` with every ``<!-- rendered: NAME[:VIEW] -->`` block rendered anew; the rest untouched."""
    def block(m: re.Match) -> str:
        name, _, view = m.group(2).partition(":")
        if name == "summary":
            body = render_summary(results)
        elif name not in results:
            raise UsageError(f"block {m.group(2)!r}: no {name}.json with a meta block")
        else:
            body = render_block(name, results[name], view or None)
        return f"{m.group(1)}\n{body}\n{m.group(4)}"  # blank lines: the comments stay out of the table
    return BLOCK.sub(block, text)


def update_results(out: Path | None, names: list[str] | None) -> list[str]:
    """Copies ``out``'s files of ``names`` (all when None) into benchmarks/results/, then re-renders RESULTS.md."""
    copied = []
    if out is not None:
        for name, _ in load_results(out).items():
            if names is None or name in names:
                shutil.copyfile(out / f"{name}.json", RESULTS_DIR / f"{name}.json")
                copied.append(name)
    RESULTS_MD.write_text(replace_blocks(RESULTS_MD.read_text(), load_results(RESULTS_DIR)))
    return copied


# -- the machine -----------------------------------------------------------------------------
def _machine() -> dict:
    def probe(cmd):
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=60).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    code = ("import jax, jaxlib, mujoco, flax, optax; "
            "print(jax.devices()[0].device_kind, '|', f'jax {jax.__version__}, jaxlib {jaxlib.__version__}, '"
            "f'mujoco {mujoco.__version__}, flax {flax.__version__}, optax {optax.__version__}')")
    card, _, versions = probe([sys.executable, "-c", code]).rpartition("\n")[-1].partition(" | ")
    cpu = next((line.split(":", 1)[1].strip() for line in probe(["lscpu"]).splitlines() if line.startswith("Model name")),
               platform.processor())
    card = card.strip() or "?"
    return {"date": dt.date.today().isoformat(), "card": "none (CPU)" if card.lower() == "cpu" else card, "cpu": f"{cpu}, {os.cpu_count()} cores",
            "versions": f"{versions}, Python {platform.python_version()}"}


def _output(stage: str, args) -> str:
    """The file stem a stage writes into."""
    output = STAGES[stage].output
    return output(args) if callable(output) else (output or stage)


def _stamp(out: Path, name: str, stages: list[str], machine: dict, commands: list[str], argv: list[str],
           started: float, prior: list[str]) -> bool:
    """Adds the meta block to ``out/name.json``, which ``stages`` of this command wrote; False if they wrote none."""
    path = out / f"{name}.json"
    data = _load(path)
    if not isinstance(data, dict) or path.stat().st_mtime < started:  # a file of an earlier command stays as it was
        print(f"  {', '.join(stages)}: no new {path.name}", flush=True)
        return False
    renderer = next((s for s in stages if STAGES[s].render is not None), STAGES[stages[0]].output)
    reproduce = [_reproduce(argv, stages)]
    if name == "success":  # its runs add up over commands, and so do the commands that made them
        reproduce = list(dict.fromkeys(prior + reproduce))
    data["meta"] = {"stage": renderer, **machine, "commands": commands, "reproduce": " && ".join(reproduce)}
    path.write_text(json.dumps(data, indent=2))
    return True


def _reproduce(argv: list[str], stages: list[str]) -> str:
    """The run_all command of ``stages``: this command line with ``DIR`` for --out and only those stages."""
    words, i = [], 0
    while i < len(argv):
        word = argv[i]
        if word == "--train-args":  # the rest of the line belongs to train.py
            words += argv[i:]
            break
        if word in ("--out", "--stages"):
            i += 1
            while word == "--stages" and i < len(argv) and not argv[i].startswith("-"):
                i += 1
            if word == "--out":
                i += 1
            continue
        if word not in ("--update-results", "--render-only"):
            words.append(word)
        i += 1
    tail = " ".join(shlex.quote(w) for w in words)
    return f"python benchmarks/run_all.py --out DIR --stages {' '.join(stages)} {tail}".strip()


# -- the command line ------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    listing = "\n".join(f"    {name:<13}{stage.about}" for name, stage in STAGES.items())
    parser = argparse.ArgumentParser(description=__doc__.format(stages=listing),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None, help="folder for the JSON files, logs and runs")
    parser.add_argument("--stages", nargs="+", default=[n for n, s in STAGES.items() if not s.opt_in], metavar="STAGE",
                        help=f"any of: {', '.join(STAGES)} (default: all but "
                             f"{', '.join(n for n, s in STAGES.items() if s.opt_in)})")
    parser.add_argument("--render-only", action="store_true", help="run nothing; render what --out holds")
    parser.add_argument("--update-results", action="store_true",
                        help="copy the new files into benchmarks/results/ and re-render benchmarks/RESULTS.md")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="fresh seeds (0 was the tuning seed)")
    parser.add_argument("--budget-s", type=float, default=600, help="training seconds per run of the success stage")
    parser.add_argument("--train-args", nargs=argparse.REMAINDER, default=[], help="extra train.py options (last)")
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--baseline-budget-s", type=float, default=1800,
                        help="baseline stage: SB3's training wall-clock, s (30 minutes)")
    parser.add_argument("--env-envs", type=int, nargs="+", default=[256, 4096, 65536])
    parser.add_argument("--throughput-envs", type=int, nargs="+", default=[256, 1024, 4096])
    parser.add_argument("--iters-per-chunk", type=int, default=50, help="throughput stage: iterations per timed chunk")
    parser.add_argument("--scan-members", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--scan-candidate", default=None, metavar="NAME",
                        help="scan stage: the members' config from this benchmarks/recipe_probe.py candidate "
                             "(its envs and precision; results in scan_NAME.json)")
    parser.add_argument("--scan-precision", default="highest", choices=["highest", "high", "default"],
                        help="scan stage: the networks' matmul precision (train.py --network-precision)")
    parser.add_argument("--compile-levers", nargs="+", default=["default"], metavar="LEVER",
                        help="compile stage: levers of benchmarks/compile_time.py (the first is the run-time reference)")
    parser.add_argument("--compile-concurrent", action="store_true",
                        help="compile stage: compile the levers at the same time, one process each (compile_concurrent.json)")
    parser.add_argument("--compile-name", default=None, metavar="NAME",
                        help="compile stage: the results file NAME.json (default compile, or compile_concurrent), "
                             "so that another set of levers keeps a table of its own")
    parser.add_argument("--recipe-candidates", nargs="+", default=["default", "n3_1024_noise"],
                        help="recipe stage: candidates of benchmarks/recipe_probe.py")
    parser.add_argument("--recipe-budget-s", type=float, default=60, help="recipe stage: seconds of training per run")
    parser.add_argument("--recipe-cache", choices=["cold", "warm"], default="cold",
                        help="recipe stage: an empty compilation cache per run, or one cache for all (each candidate's "
                             "first run fills it, the later ones start warm)")
    parser.add_argument("--recipe-extra", default="", metavar="OPTIONS",
                        help="recipe stage: train.py options added to every run, e.g. --recipe-extra=--executable-cache")
    parser.add_argument("--recipe-name", default=None, metavar="NAME",
                        help="recipe stage: the results file NAME.json (default recipe), so that another comparison "
                             "keeps a table of its own")
    parser.add_argument("--peers-contenders", nargs="+", default=["snn", "mlp", "brax_ppo", "brax_sac"])
    parser.add_argument("--peers-budget-s", type=float, default=600, help="peers stage: wall-clock per contender, compile included")
    parser.add_argument("--peers-ours-options", default="", metavar='"OPTIONS"',
                        help="peers stage: train.py options for our contenders instead of the defaults")
    parser.add_argument("--peers-sweep", action="store_true", help="peers stage: sweep the Brax contenders first")
    parser.add_argument("--sim2sim-checkpoint", default=CHECKPOINT, help=f"sim2sim stage: the policy ({CHECKPOINT})")
    parser.add_argument("--broad-dir", default=None,
                        help="broad stage: a folder of BROAD .hdf5 trials (Laidig et al. 2021; the stage is skipped without it)")
    parser.add_argument("--stage-timeout-s", type=float, default=None, help="kill any one command after this long")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    try:
        unknown = [s for s in args.stages if s not in STAGES]
        if unknown:
            raise UsageError(f"unknown stage {unknown[0]!r}: choose from {', '.join(STAGES)}")
        if args.out is None:
            if not (args.render_only and args.update_results):
                raise UsageError("--out DIR is required (only --render-only --update-results works without it)")
            update_results(None, None)
            print(f"re-rendered {RESULTS_MD.relative_to(ROOT)} from {RESULTS_DIR.relative_to(ROOT)}/")
            return 0
        STAGE_TIMEOUT["s"] = args.stage_timeout_s
        out = args.out.resolve()
        out.mkdir(parents=True, exist_ok=True)
        written = None
        if not args.render_only:
            machine = _machine()
            before = _load(out / "commands.json") or {}
            earlier = ((_load(out / "success.json") or {}).get("meta") or {}).get("reproduce")
            prior = earlier.split(" && ") if earlier else []
            started = time.time()
            for name in args.stages:
                print(f"== {name}", flush=True)
                STAGES[name].run(args, out)
            commands = _load(out / "commands.json") or {}
            by_output: dict[str, list[str]] = {}
            for name in args.stages:
                by_output.setdefault(_output(name, args), []).append(name)
            written = []
            for output, stages in by_output.items():
                ran = commands.get(output, [])
                # the runs of a success file add up over commands; any other file is this command's alone
                kept = list(dict.fromkeys(ran)) if output == "success" else ran[len(before.get(output, [])):]
                if _stamp(out, output, stages, machine, kept, argv, started, prior):
                    written.append(output)
        text = render_results(load_results(out))
        (out / "results.md").write_text(text)
        print("\n" + text)
        if args.update_results:
            copied = update_results(out, written)
            print(f"copied {', '.join(copied) or 'nothing'} into {RESULTS_DIR.relative_to(ROOT)}/; "
                  f"re-rendered {RESULTS_MD.relative_to(ROOT)}")
    except UsageError as err:
        print(f"run_all.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
