"""The stages that run the product's own command lines: ``train.py`` to 0.95, ``evaluate.py``.

The ``success`` stage trains one run per seed with ``train.py --stop-success 0.95`` (the
``mlp`` stage one more with the MLP actor); ``evaluate`` scores every run's policy with
``evaluate.py`` on targets of ``EVAL_SEED``, which no training or tuning used. Each of them
rewrites ``out/success.json`` from the run folders (``collect_success``). The ``imu`` stage is
``evaluate.py --imu`` itself; its table is ``render_imu``.
"""

from __future__ import annotations

import csv
import json
import os
import statistics
from pathlib import Path

from benchmarks._tables import fixed, markdown_table, si3
from benchmarks.runner import load_json, python_command, run_command

EVAL_SEED = 12345  # fresh targets: no training seed or tuning run used it
ACTORS = {"snn": "SAN", "mlp": "MLP"}


# -- running ---------------------------------------------------------------------------------
def cache_state() -> str:
    """Whether train.py will find its persistent compile cache filled (warm) or not (cold)."""
    path = Path(os.environ.get("SNNTD3_CACHE_DIR") or Path.home() / ".cache" / "snntd3_jax" / "xla")
    return "warm" if path.is_dir() and any(path.iterdir()) else "cold"


def train(args, out: Path, seed: int, actor: str) -> None:
    """One ``train.py`` run to 0.95 in ``out/runs/ACTOR_seedSEED``, then ``out/success.json`` anew."""
    run = out / "runs" / f"{actor}_seed{seed}"
    cache = cache_state()
    run_command(python_command(
        "train.py", "--num-envs", args.num_envs, "--stop-success", 0.95, "--time-budget-s", args.budget_s,
        "--eval-every", 4, "--seed", seed, "--actor", actor, "--out", run, "--overwrite", *args.train_args),
        out, "success", timeout=args.budget_s + 400)
    if run.is_dir():
        (run / "cache.txt").write_text(cache)
    collect_success(out)


def run_success(args, out: Path) -> None:
    for seed in args.seeds:
        train(args, out, seed, "snn")


def run_mlp(args, out: Path) -> None:
    train(args, out, args.seeds[0], "mlp")


def run_evaluate(args, out: Path) -> None:
    for run in sorted((out / "runs").glob("*_seed*")):
        if (run / "policy").exists() and not (run / "eval.json").exists():
            run_command(python_command("evaluate.py", "--checkpoint", run / "policy", "--episodes", args.eval_episodes,
                                       "--seed", EVAL_SEED, "--json", run / "eval.json"), out, "success")
    collect_success(out)


# -- out/success.json ------------------------------------------------------------------------
def _flat_config(path: Path) -> dict | None:
    """A run's config.json as flat fields (either format), or None where it cannot be read."""
    from snntd3_jax.config import TrainConfig

    values = load_json(path)
    try:
        return TrainConfig.from_dict(values).flat()
    except (TypeError, ValueError):
        return None


def collect_success(out: Path) -> None:
    """Writes out/success.json from the runs of the success, mlp and evaluate stages (out/runs/*)."""
    runs = []
    for run in sorted((out / "runs").glob("*_seed*")):
        summary, config = load_json(run / "summary.json"), _flat_config(run / "config.json")
        if summary is None or config is None:
            continue
        first = summary.get("first_success") or {}
        cache = (run / "cache.txt").read_text().strip() if (run / "cache.txt").exists() else None
        runs.append({
            "run": run.name, "actor": config["actor"], "seed": config["seed"],
            "budget_s": config["time_budget_s"], "network_precision": config["network_precision"],
            "compile_s": summary["compile_s"], "cache": cache,
            "wall_s": first.get("wall_s"), "train_s": first.get("train_s"), "env_steps": first.get("env_steps"),
            "total_wall_s": summary["wall_s"], "total_env_steps": summary["env_steps"],
            **_train_step(run / "log.csv"),
            "curve": _curve(run / "log.csv"),
            "eval": load_json(run / "eval.json"),
        })
    if runs:
        (out / "success.json").write_text(json.dumps({"runs": runs}, indent=2))


def _log_rows(path: Path) -> list[dict]:
    try:
        with open(path) as f:
            return list(csv.DictReader(f))
    except OSError:
        return []


def _train_step(path: Path) -> dict:
    """The median env steps/s and updates/s of a run's chunks (its log.csv)."""
    rows = _log_rows(path)
    if not rows:
        return {}
    return {"env_steps_per_s": statistics.median(float(r["env_steps_per_s"]) for r in rows),
            "updates_per_s": statistics.median(float(r["updates_per_s"]) for r in rows)}


def _curve(path: Path) -> list[dict]:
    return [{"env_steps": int(r["env_steps"]), "wall_s": float(r["wall_s"]), "train_s": float(r["train_s"]),
             "reached_rate": float(r["eval_reached_rate"]), "held_rate": float(r["eval_held_rate"])}
            for r in _log_rows(path) if r.get("eval_reached_rate")]


# -- rendering -------------------------------------------------------------------------------
def run_label(r: dict) -> str:
    """``SAN seed 3`` (and the run's note, if it has one)."""
    label = f"{ACTORS.get(r['actor'], r['actor'])} seed {r['seed']}"
    return label + (f", {r['note']}" if r.get("note") else "")


def san_median(data: dict) -> tuple[list[float], float]:
    """Wall-clock to 0.95 of each SAN run, s (inf where not reached), and their median."""
    walls = [r["wall_s"] if r["wall_s"] is not None else float("inf") for r in data["runs"] if r["actor"] == "snn"]
    return walls, (statistics.median(walls) if walls else float("nan"))


def _success_row(r: dict) -> list:
    ev = r.get("eval")
    reached = r["wall_s"] is not None
    budget = f" in {r['budget_s']:.0f} s of training" if r.get("budget_s") else ""
    return [
        run_label(r),
        fixed(r["compile_s"], ".1f", " s") + (f" ({r['cache']})" if r.get("cache") else ""),
        fixed(r["wall_s"], ".1f", " s") if reached else f"not reached{budget} ({r['total_wall_s']:.1f} s wall)",
        fixed(r["train_s"], ".1f", " s") if reached else None,
        f"{r['env_steps'] / 1e6:.2f}M" if reached else f"{r['total_env_steps'] / 1e6:.2f}M at the end",
        None if r.get("env_steps_per_s") is None else f"{si3(r['env_steps_per_s'])} / {r['updates_per_s']:,.0f}",
        None if not ev else f"{ev['reached_rate']:.3f} / {ev['held_rate']:.3f} / {ev['final_distance_mm_median']:.2f} mm",
    ]


def render_success(data: dict) -> str:
    """Wall-clock to 0.95 per run, the evaluate.py check, and the median over the SAN seeds."""
    table = markdown_table(["run", "compile", "wall-clock to 0.95 (compile included)", "training time then",
                            "env steps then", "train step: env steps/s / updates/s",
                            f"evaluate.py --seed {EVAL_SEED}: reached / held / median distance"],
                           [_success_row(r) for r in data["runs"]], "lrrrrrl")
    seeds, median = san_median(data)
    if len(seeds) > 1:
        reached = sum(w != float("inf") for w in seeds)
        text = "not reached" if median == float("inf") else f"{median:.1f} s"
        table += f"\n\nSAN: {reached} of {len(seeds)} seeds reached 0.95 (reached and held); median wall-clock {text}."
    return table


def render_success_compile(data: dict) -> str:
    """Compile time of each run (what train.py compiles before its first step), cold or warm cache."""
    rows = [[run_label(r), r.get("cache"), fixed(r["compile_s"], ".1f", " s")] for r in data["runs"]]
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
    return markdown_table(["env steps", *(run_label(r) for r in runs)], rows, "r" + "l" * len(runs), drop_empty=False)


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
