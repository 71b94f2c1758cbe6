#!/usr/bin/env python3
"""Sim-to-sim on identical episodes: a trained policy on MJX and on classic MuJoCo.

Each episode's start pose and target are drawn once from ``--seed``; both backends run it
under the same deterministic policy (see ``snntd3_jax.sim2sim``). Prints the reached and held
rates on each backend, their per-episode agreement, and how far the observations drift apart.

    python benchmarks/sim2sim.py --checkpoint checkpoints/reacher3d_snn --episodes 1000 --seed 777 --json out.json
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", type=Path, required=True, help="policy directory, run directory or one checkpoint step")
    p.add_argument("--episodes", type=int, default=1000, help="episodes, the same ones on both backends (1000)")
    p.add_argument("--seed", type=int, default=777, help="seed of the starts and targets (777)")
    p.add_argument("--success-radius", type=float, default=None, help="metres (default: the one trained for)")
    p.add_argument("--chunk", type=int, default=250, help="classic envs stepped in lockstep (250)")
    p.add_argument("--json", type=Path, default=None, help="write the summary here")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.chunk < 1:
        print("sim2sim.py: error: --episodes and --chunk must be >= 1", file=sys.stderr)
        return 2
    if args.success_radius is not None and not args.success_radius > 0:
        print("sim2sim.py: error: --success-radius must be > 0", file=sys.stderr)
        return 2

    import jax

    from snntd3_jax import runtime
    from snntd3_jax.checkpoint import CheckpointError
    from snntd3_jax.policy import load_policy
    from snntd3_jax.sim2sim import run_policy_sim2sim

    runtime.configure("highest", compilation_cache=True)
    try:
        policy = load_policy(args.checkpoint)
    except CheckpointError as err:
        print(f"sim2sim.py: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    result = run_policy_sim2sim(policy, args.episodes, args.seed, args.success_radius, args.chunk)
    summary = {
        "checkpoint": str(args.checkpoint),
        "actor": policy.config.actor,
        **result.summary(),
        "wall_s": time.perf_counter() - start,
        "device": jax.devices()[0].device_kind,
        "host": platform.node(),
        "per_episode": {
            "start_qpos": result.start_qpos.tolist(),
            "target": result.target.tolist(),
            **{
                f"{name}_{field}": getattr(run, field).tolist()
                for name, run in (("mjx", result.mjx), ("classic", result.classic))
                for field in ("reached", "held", "final_distance")
            },
        },
    }
    print_table(summary)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


def print_table(s: dict) -> None:
    m, c, a = s["mjx"], s["classic"], s["agreement"]
    print(f"{s['episodes']} episodes (seed {s['seed']}, {s['episode_length']} steps, radius {1e3 * s['success_radius_m']:g} mm), "
          f"the same starts and targets on both backends")
    print(f"{'':<22}{'MJX':>10}{'classic':>10}")
    print(f"{'reached rate':<22}{m['reached_rate']:>10.3f}{c['reached_rate']:>10.3f}")
    print(f"{'held rate':<22}{m['held_rate']:>10.3f}{c['held_rate']:>10.3f}")
    print(f"{'median final dist mm':<22}{m['final_distance_mm_median']:>10.2f}{c['final_distance_mm_median']:>10.2f}")
    print(f"{'failed (non-finite)':<22}{m['failed_episodes']:>10d}{c['failed_episodes']:>10d}")
    print(f"{'agreement':<22}{'both':>8}{'only MJX':>10}{'only cl.':>10}{'neither':>9}{'same':>8}")
    for field in ("reached", "held"):
        t = a[field]
        print(f"{field:<22}{t['both']:>8}{t['only_mjx']:>10}{t['only_classic']:>10}{t['neither']:>9}{a[field + '_same_rate']:>8.3f}")
    g = s["final_distance_gap_mm"]
    print(f"final distance |MJX - classic|: median {g['median']:.4f} mm, p95 {g['p95']:.4f} mm, max {g['max']:.3f} mm")
    d = s["observation_divergence"]
    print("observation divergence (max |difference| over the 15 continuous values; 0.01 = 0.5 mm of fingertip offset):")
    print("  " + ", ".join(f"step {k}: median {v['median']:.1e}, max {v['max']:.1e}" for k, v in d["by_step"].items()))
    first = d["first_step_apart_by_0.01_median"]
    print(f"  episodes apart by > 0.01 at some step: {d['episodes_apart_by_0.01']}"
          + ("" if first is None else f" (median first step {first:.0f})"))
    print("  each episode's largest difference, median / p95 / max over episodes: " + "; ".join(
        f"{k} {v['median']:.1e} / {v['p95']:.1e} / {v['max']:.1e}" for k, v in d["episode_max_by_group"].items()))
    print(f"  steps with a 0/1 flag differing: {100 * d['flag_mismatch_step_rate']:.3f}% "
          f"(in {d['episodes_with_a_flag_mismatch']} episodes)")


if __name__ == "__main__":
    sys.exit(main())
