#!/usr/bin/env python3
"""Runs the benchmarks of benchmarks/RESULTS.md and writes their tables.

Each stage is one of the scripts in this folder (or train.py / evaluate.py) in a subprocess,
writing JSON into ``--out``; the tables are rendered from those files into
``--out/results.md`` with the date, card, CPU, versions and the exact commands. Stages:

    env         benchmarks/env_throughput.py (MJX at several batch sizes, classic MuJoCo on all cores)
    throughput  benchmarks/train_throughput.py (train step at 256 / 1,024 / 4,096 envs, SAN and MLP)
    compile     benchmarks/compile_time.py --warm (cold and warm persistent-cache compile)
    success     train.py --stop-success 0.95 for each of --seeds (SAN)
    mlp         the same for the MLP actor, first seed, under the same training budget
    evaluate    evaluate.py --episodes 1000 --seed 12345 on every run of the success stage
    baseline    benchmarks/sb3_baseline.py (SB3 TD3 on classic MuJoCo) under a wall-clock budget
    exec        benchmarks/exec_time.py (SAN per action: numpy, JAX CPU, JAX GPU)
    scan        benchmarks/scan_scaling.py (1, 16, 64 members)
    peers       benchmarks/peers.py (SAN, MLP, Brax PPO, Brax SAC to 0.95 under one wall-clock budget each);
                only when named in --stages, since it takes 40 minutes or more (needs the brax extra)

Stages may run on different calls (``--stages``); ``--render-only`` re-renders what ``--out``
holds. On a GPU host with the dependencies installed:

    python benchmarks/run_all.py --out runs/bench             # everything (about 40 minutes)
    python benchmarks/run_all.py --out runs/bench --stages success --seeds 1 2 3
    python benchmarks/run_all.py --out runs/bench --render-only
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import shlex
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STAGES = ["env", "throughput", "compile", "success", "mlp", "evaluate", "baseline", "exec", "scan"]
OPT_IN_STAGES = ["peers"]  # run only when named
EVAL_SEED = 12345
STAGE_TIMEOUT = {"s": None}  # set from --stage-timeout-s  # fresh targets: no training seed or tuning run used it


def _py(script: str, *args) -> list[str]:
    return [sys.executable, str(ROOT / script), *map(str, args)]


def _run(cmd: list[str], out: Path, name: str, timeout: float | None = None, env: dict | None = None) -> int:
    """Runs ``cmd`` with its output teed to ``out/name.log``; records the command.

    ``timeout`` (or ``--stage-timeout-s``) kills the child after that many seconds.
    """
    timeout = timeout or STAGE_TIMEOUT["s"]
    shown = " ".join(shlex.quote(str(c)) for c in cmd).replace(sys.executable, "python").replace(str(ROOT) + "/", "")
    print(f"$ {shown}", flush=True)
    commands = _load(out / "commands.json") or {}
    commands.setdefault(name, []).append(shown)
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


# -- stages --------------------------------------------------------------------------------
def stage_env(args, out: Path) -> None:
    _run(_py("benchmarks/env_throughput.py", "--envs", *args.env_envs, "--json", out / "env.json"), out, "env")


def stage_throughput(args, out: Path) -> None:
    _run(_py("benchmarks/train_throughput.py", "--envs", *args.throughput_envs, "--actors", "snn", "mlp",
             "--iters-per-chunk", args.iters_per_chunk, "--json", out / "throughput.json"), out, "throughput")


def stage_compile(args, out: Path) -> None:
    _run(_py("benchmarks/compile_time.py", "--warm", "--num-envs", args.num_envs, "--json", out / "compile.json"),
         out, "compile")


def _train_cmd(args, out: Path, seed: int, actor: str) -> list[str]:
    return _py("train.py", "--num-envs", args.num_envs, "--stop-success", 0.95, "--time-budget-s", args.budget_s,
               "--eval-every", 4, "--seed", seed, "--actor", actor, "--out", out / "runs" / f"{actor}_seed{seed}",
               *args.train_args)


def stage_success(args, out: Path) -> None:
    for seed in args.seeds:
        _run(_train_cmd(args, out, seed, "snn"), out, "success", timeout=args.budget_s + 400)


def stage_mlp(args, out: Path) -> None:
    _run(_train_cmd(args, out, args.seeds[0], "mlp"), out, "success", timeout=args.budget_s + 400)


def stage_evaluate(args, out: Path) -> None:
    for run in sorted((out / "runs").glob("*_seed*")):
        if (run / "policy").exists() and not (run / "eval.json").exists():
            _run(_py("evaluate.py", "--checkpoint", run / "policy", "--episodes", args.eval_episodes, "--seed", EVAL_SEED,
                     "--json", run / "eval.json"), out, "evaluate")


def stage_baseline(args, out: Path) -> None:
    budget = args.baseline_budget_s
    if budget is None:  # at least what our slowest successful run needed, at most 30 minutes
        walls = [r["wall_s"] for r in _success_rows(out) if r["actor"] == "snn" and r["wall_s"] is not None]
        budget = min(1800.0, max([300.0, *walls]))
    _run(_py("benchmarks/sb3_baseline.py", "--budget-s", f"{budget:.0f}", "--eval-every-s", f"{budget / 3:.0f}",
             "--eval-episodes", 100, "--final-eval-episodes", args.eval_episodes, "--eval-workers", 6,
             "--torch-threads", 1, "--device", "cpu", "--json", out / "baseline.json"),
         out, "baseline", env={"OMP_NUM_THREADS": "1"})


def stage_exec(args, out: Path) -> None:
    _run(_py("benchmarks/exec_time.py", "--json", out / "exec.json"), out, "exec")


def stage_scan(args, out: Path) -> None:
    _run(_py("benchmarks/scan_scaling.py", "--members", *args.scan_members, "--num-envs", args.num_envs,
             "--iters-per-chunk", 25, "--warmup-steps", 0, "--network-precision", args.scan_precision,
             "--json", out / "scan.json"), out, "scan")


def stage_peers(args, out: Path) -> None:
    _run(_py("benchmarks/peers.py", "--contenders", *args.peers_contenders, "--budget-s", args.peers_budget_s,
             *(["--sweep"] if args.peers_sweep else []), "--json", out / "peers.json", "--plot", out / "peers.png"),
         out, "peers")


# -- rendering -----------------------------------------------------------------------------
def _success_rows(out: Path) -> list[dict]:
    rows = []
    for run in sorted((out / "runs").glob("*_seed*")):
        summary, config = _load(run / "summary.json"), _load(run / "config.json")
        if summary is None or config is None:
            continue
        first = summary.get("first_success")
        rows.append({
            "run": run.name,
            "actor": config.get("actor", "?"),
            "seed": config.get("seed"),
            "compile_s": summary["compile_s"],
            "wall_s": first["wall_s"] if first else None,
            "train_s": first["train_s"] if first else None,
            "env_steps": first["env_steps"] if first else None,
            "total_wall_s": summary["wall_s"],
            "total_env_steps": summary["env_steps"],
            "last_eval": summary.get("last_eval") or {},
            "eval": _load(run / "eval.json"),
        })
    return rows


def _fmt(x, spec=".1f", none="-"):
    return none if x is None else format(x, spec)


def render(out: Path) -> str:
    meta = _load(out / "meta.json") or {}
    commands = _load(out / "commands.json") or {}
    lines = [f"Rendered by `python benchmarks/run_all.py` from `{out}` on {meta.get('date', '?')}.", "",
             f"- card: {meta.get('card', '?')}", f"- CPU: {meta.get('cpu', '?')}",
             f"- versions: {meta.get('versions', '?')}", "- matmul precision: highest (float32, no TF32)", ""]

    def cmds(name):
        return [f"    {c}" for c in commands.get(name, [])] + [""]

    env = _load(out / "env.json")
    if env:
        classic = env["classic"]["steps_per_s"]
        lines += ["### Environment step", ""] + cmds("env")
        lines += ["| envs | MJX steps/s | compile s | vs classic MuJoCo | MJX, MuJoCo default solver options |",
                  "| ---: | ---: | ---: | ---: | ---: |"]
        for i, r in enumerate(env["mjx"]):
            slow = env["mjx_default_options"][i]["steps_per_s"] / 1e6 if env["mjx_default_options"] else float("nan")
            lines.append(f"| {r['num_envs']:,} | {r['steps_per_s'] / 1e6:.2f}M | {r['compile_s']:.1f} | "
                         f"{r['steps_per_s'] / classic:.1f}x | {slow:.2f}M |")
        lines += ["", f"Classic MuJoCo (`mujoco.rollout`, {env['classic'].get('threads')} threads): "
                      f"{classic / 1e6:.2f}M steps/s.", ""]
    tp = _load(out / "throughput.json")
    if tp:
        lines += ["### Train step throughput", ""] + cmds("throughput")
        lines += ["| actor | envs | env steps/s | gradient updates/s | compile s |", "| --- | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['actor']} | {r['num_envs']:,} | {r['env_steps_per_s'] / 1e3:.1f}k | {r['updates_per_s']:,.0f} | "
                  f"{r['compile_s']:.1f} |" for r in tp["rows"]]
        lines.append("")
    comp = _load(out / "compile.json")
    if comp:
        lines += ["### Compile time (init + chunk + evaluation)", ""] + cmds("compile")
        lines += ["| variant | cache | total s (lower + compile) | chunk compile s |", "| --- | --- | ---: | ---: |"]
        lines += [f"| {r['variant']} | {r['phase']} | {r['total_s']:.1f} | {r['compile_s']['chunk']:.1f} |"
                  for r in comp["rows"] if "error" not in r]
        lines.append("")
    rows = _success_rows(out)
    if rows:
        lines += ["### Wall-clock to 0.95 reached and held (1,000 fresh targets)", ""] + cmds("success") + cmds("evaluate")
        lines += ["| run | compile s | wall-clock to 0.95 s | training s | env steps | evaluate.py reached / held / median mm |",
                  "| --- | ---: | ---: | ---: | ---: | --- |"]
        for r in rows:
            ev = r["eval"]
            ev_text = f"{ev['reached_rate']:.3f} / {ev['held_rate']:.3f} / {ev['final_distance_mm_median']:.2f}" if ev else "-"
            reached = f"{r['env_steps'] / 1e6:.2f}M" if r["env_steps"] else f"not reached ({r['total_env_steps'] / 1e6:.2f}M)"
            lines.append(f"| {r['run']} | {r['compile_s']:.1f} | {_fmt(r['wall_s'])} | {_fmt(r['train_s'])} | {reached} | {ev_text} |")
        snn = [r for r in rows if r["actor"] == "snn"]
        walls = [r["wall_s"] if r["wall_s"] is not None else float("inf") for r in snn]
        if walls:
            median = statistics.median(walls)
            lines += ["", f"SAN: {sum(w != float('inf') for w in walls)} of {len(walls)} seeds reached it; median "
                          f"wall-clock {'not reached' if median == float('inf') else format(median, '.1f') + ' s'}.", ""]
    base = _load(out / "baseline.json")
    if base:
        t, f = base["training"], base["final_eval"]
        hit = base.get("time_to_0.95")
        lines += ["### Baseline: SB3 TD3 on classic MuJoCo", ""] + cmds("baseline")
        lines += [f"Budget {t['budget_s']:.0f} s: {t['env_steps']:,} env steps ({t['env_steps_per_s']:.1f}/s); final "
                  f"reached {f['reached_rate']:.3f}, held {f['held_rate']:.3f}; time to 0.95: "
                  f"{'not reached' if hit is None else format(hit['train_time_s'], '.0f') + ' s'}.", ""]
    ex = _load(out / "exec.json")
    if ex:
        lines += ["### SAN execution time per action (batch 1)", ""] + cmds("exec")
        lines += ["| implementation | device | median ms | p95 ms | max diff to numpy |", "| --- | --- | ---: | ---: | ---: |"]
        lines += [f"| {r['implementation']} | {r['device']} | {r['median_ms']:.4f} | {r['p95_ms']:.4f} | {r['max_diff']:.1e} |" for r in ex]
        lines.append("")
    scan = _load(out / "scan.json")
    if scan:
        one = next((r["chunk_s"] for r in scan["rows"] if r["members"] == 1), float("nan"))
        lines += ["### Scans", ""] + cmds("scan")
        lines += ["| members | chunk s | time / time(1) | MiB per member | compile s |", "| ---: | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['members']} | {r['chunk_s']:.3f} | {r['chunk_s'] / one:.2f} | {r['memory_per_member_mib']:.0f} | "
                  f"{r['compile_s']:.1f} |" for r in scan["rows"]]
        lines.append("")
    peers = _load(out / "peers.json")
    if peers:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from peers import render_markdown

        lines += ["### Peers: time to 0.95 under one wall-clock budget", "", render_markdown(peers),
                  "Held rate against wall-clock: `peers.png`.", ""]
    return "\n".join(lines)


def _machine() -> dict:
    def probe(cmd):
        try:
            return subprocess.run(cmd, capture_output=True, text=True, timeout=60).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    code = ("import jax, jaxlib, mujoco, flax, optax; from mujoco import mjx; "
            "print(jax.devices()[0].device_kind, '|', f'jax {jax.__version__}, jaxlib {jaxlib.__version__}, '"
            "f'mujoco {mujoco.__version__}, flax {flax.__version__}, optax {optax.__version__}')")
    card, _, versions = probe([sys.executable, "-c", code]).rpartition("\n")[-1].partition(" | ")
    cpu = next((line.split(":", 1)[1].strip() for line in probe(["lscpu"]).splitlines() if line.startswith("Model name")),
               platform.processor())
    return {"date": dt.date.today().isoformat(), "card": card or "?", "cpu": f"{cpu}, {os.cpu_count()} cores",
            "versions": f"{versions}, Python {platform.python_version()}"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="folder for the JSON files, logs and runs")
    parser.add_argument("--stages", nargs="+", default=STAGES, choices=STAGES + OPT_IN_STAGES)
    parser.add_argument("--render-only", action="store_true")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="fresh seeds (0 was the tuning seed)")
    parser.add_argument("--budget-s", type=float, default=600, help="training seconds per run of the success stage")
    parser.add_argument("--train-args", nargs=argparse.REMAINDER, default=[], help="extra train.py options (last)")
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--baseline-budget-s", type=float, default=None,
                        help="default: the slowest SAN run's wall-clock to 0.95, within [300, 1800] s")
    parser.add_argument("--env-envs", type=int, nargs="+", default=[256, 4096, 65536])
    parser.add_argument("--throughput-envs", type=int, nargs="+", default=[256, 1024, 4096])
    parser.add_argument("--iters-per-chunk", type=int, default=50, help="throughput stage: iterations per timed chunk")
    parser.add_argument("--scan-members", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--scan-precision", default="highest", choices=["highest", "high", "default"],
                        help="scan stage: the networks' matmul precision (train.py --network-precision)")
    parser.add_argument("--peers-contenders", nargs="+", default=["snn", "mlp", "brax_ppo", "brax_sac"])
    parser.add_argument("--peers-budget-s", type=float, default=600, help="peers stage: wall-clock per contender, compile included")
    parser.add_argument("--peers-sweep", action="store_true", help="peers stage: sweep the Brax contenders first")
    parser.add_argument("--stage-timeout-s", type=float, default=None, help="kill any one command after this long")
    args = parser.parse_args()
    STAGE_TIMEOUT["s"] = args.stage_timeout_s
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    if not args.render_only:
        if not (out / "meta.json").exists():
            (out / "meta.json").write_text(json.dumps(_machine(), indent=2))
        for name in args.stages:
            print(f"== {name}", flush=True)
            globals()[f"stage_{name}"](args, out)
    text = render(out)
    (out / "results.md").write_text(text + "\n")
    print("\n" + text)


if __name__ == "__main__":
    main()
