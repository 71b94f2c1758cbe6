#!/usr/bin/env python3
"""Sim-to-sim on identical episodes: a trained policy on MJX and on classic MuJoCo.

Each episode's start pose and target are drawn once from ``--seed``; both backends run it
under the same deterministic policy (see ``snntd3_jax.policy.sim2sim``). Prints the reached and held
rates on each backend, their per-episode agreement, and how far the observations drift apart;
``--json`` keeps those figures and each episode's reached / held flags (no observations).

    python benchmarks/sim2sim_table.py --checkpoint checkpoints/reacher3d_snn --episodes 1000 --seed 777 --json out.json
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

from benchmarks._tables import fixed, markdown_table, sci, show_and_save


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
        print("sim2sim_table.py: error: --episodes and --chunk must be >= 1", file=sys.stderr)
        return 2
    if args.success_radius is not None and not args.success_radius > 0:
        print("sim2sim_table.py: error: --success-radius must be > 0", file=sys.stderr)
        return 2

    import jax

    from snntd3_jax.training import runtime
    from snntd3_jax.files import CheckpointError
    from snntd3_jax.policy.loader import load_policy
    from snntd3_jax.policy.sim2sim import run_policy_sim2sim

    runtime.configure("highest", compilation_cache=True)
    try:
        policy = load_policy(args.checkpoint)
    except CheckpointError as err:
        print(f"sim2sim_table.py: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    result = run_policy_sim2sim(policy, args.episodes, args.seed, args.success_radius, args.chunk)
    summary = {
        "checkpoint": str(args.checkpoint),
        "actor": policy.config.network.actor,
        **result.summary(),
        "wall_s": time.perf_counter() - start,
        "device": jax.devices()[0].device_kind,
        "host": platform.node(),
        "per_episode": episode_flags(result),
    }
    show_and_save(summary, render_markdown, args.json)
    return 0


def episode_flags(result) -> dict:
    """Each episode's reached and held on both backends, one character an episode ("1" or "0")."""
    return {f"{name}_{field}": "".join("1" if x else "0" for x in getattr(run, field))
            for name, run in (("mjx", result.mjx), ("classic", result.classic)) for field in ("reached", "held")}


def render_markdown(s: dict) -> str:
    """Rates per backend, the per-episode agreement on reached and held, and how far the runs drift apart."""
    m, c, a = s["mjx"], s["classic"], s["agreement"]
    head = (f"{s['episodes']:,} episodes (seed {s['seed']}, {s['episode_length']} steps, "
            f"radius {1e3 * s['success_radius_m']:g} mm), the same starts and targets on both backends:")
    rates = markdown_table(["", "MJX", "classic MuJoCo"], [
        ["reached rate", f"{m['reached_rate']:.3f}", f"{c['reached_rate']:.3f}"],
        ["held rate", f"{m['held_rate']:.3f}", f"{c['held_rate']:.3f}"],
        ["median final distance", fixed(m["final_distance_mm_median"], ".2f", " mm"),
         fixed(c["final_distance_mm_median"], ".2f", " mm")],
        ["failed (non-finite physics)", str(m["failed_episodes"]), str(c["failed_episodes"])],
    ], "lrr")
    agree = markdown_table(["episodes", "both", "only MJX", "only classic", "neither", "same outcome"], [
        [field, *(f"{a[field][k]:,}" for k in ("both", "only_mjx", "only_classic", "neither")),
         f"{a[field + '_same_rate']:.3f}"] for field in ("reached", "held")], "lrrrrr")
    g, d = s["final_distance_gap_mm"], s["observation_divergence"]
    gap = (f"Gap between the two runs' final distances, per episode: median {g['median']:.4f} mm, "
           f"p95 {g['p95']:.4f} mm, max {g['max']:.3f} mm.")
    by_step = markdown_table(["step", "median", "p95", "max"], [
        [k, sci(v["median"]), sci(v["p95"]), sci(v["max"])] for k, v in d["by_step"].items()], "rrrr")
    groups = markdown_table(["observed values", "median", "p95", "max"], [
        [f"`{k}`", sci(v["median"]), sci(v["p95"]), sci(v["max"])] for k, v in d["episode_max_by_group"].items()],
        "lrrr")
    first = d["first_step_apart_by_0.01_median"]
    apart = (f"Episodes whose runs differ by more than 0.01 (0.5 mm of fingertip offset) at some step: "
             f"{d['episodes_apart_by_0.01']:,}" + ("" if first is None else f" (median first step {first:.0f})")
             + f"; steps with a 0/1 flag (ground, self-collision, within the radius) differing: "
             f"{100 * d['flag_mismatch_step_rate']:.3f}% (in {d['episodes_with_a_flag_mismatch']:,} episodes).")
    return "\n\n".join([
        head, rates, agree, gap,
        "Observation divergence at a step: the largest absolute difference over the 15 continuous observed values "
        "(0.01 is 0.5 mm of fingertip offset), over episodes:",
        by_step, "Each episode's largest difference over its steps, by group of observed values, over episodes:",
        groups, apart])


if __name__ == "__main__":
    sys.exit(main())
