#!/usr/bin/env python3
"""Following moving targets: how far behind a target that moves the fingertip stays.

An IMU moves the target while the arm follows; a policy trained on fixed targets may reach each
one and still follow poorly (or not at all from the postures the motion leaves it in). Here
each policy runs on MJX episodes whose target moves (``Reacher3D(target_motion=...)``: "glides"
move it along minimum-jerk paths of 0.8-1.5 s to a fresh target after holds of 1-2 s, "jumps"
move it at once), deterministic actions, the same episodes for every policy. Per motion and
policy it reports, over every step after the first ``--settle-s`` seconds (the first reach from
the start pose): the tracking error (the fingertip-to-target distance, median and p95, mm) and
the share of that time spent within the success radius (5 mm).

    python benchmarks/following.py --checkpoint release=checkpoints/reacher3d_snn --json following.json
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

from benchmarks._tables import fixed, markdown_table, show_and_save
from benchmarks.posture_trap import parse_checkpoint

MOTIONS = ("glides", "jumps")
ERROR_SLICE = slice(12, 15)  # the observation's 20 x (target - fingertip), metres (envs/task.py)
ERROR_SCALE = 20.0


def tracking_errors(policy, motion: str, episodes: int, steps: int, seed: int) -> np.ndarray:
    """(steps, episodes) fingertip-to-target distances, metres, of ``policy`` on moving targets.

    Every episode runs ``steps`` steps (no reset inside: the episode length is ``steps``), each
    from its own start and first target drawn from ``seed``.
    """
    import jax
    import jax.numpy as jnp

    from envs import Reacher3D

    env = Reacher3D(episode_length=steps, success_radius=policy.config.env.success_radius, target_motion=motion)

    @jax.jit
    def rollout(params, key):
        state = jax.vmap(env.reset)(jax.random.split(key, episodes))

        def body(state, _):
            state = jax.vmap(env.step)(state, policy.module.apply(params, state.obs, policy.neuron))
            # the observation before an automatic reset (the last step's), whose error is the step's
            error = state.final_obs[..., ERROR_SLICE] / ERROR_SCALE
            return state, jnp.linalg.norm(error, axis=-1)

        return jax.lax.scan(body, state, None, length=steps)[1]

    return np.asarray(rollout(policy.params, jax.random.PRNGKey(seed)))


def summarise(errors: np.ndarray, settle_steps: int, radius: float) -> dict:
    """Median and p95 of the error (mm) and the share of steps within ``radius``, after ``settle_steps``."""
    kept = errors[settle_steps:].ravel()
    return {
        "error_mm_median": 1e3 * float(np.median(kept)),
        "error_mm_p95": 1e3 * float(np.percentile(kept, 95)),
        "within_radius_share": float(np.mean(kept < radius)),
        "steps_scored": int(kept.size),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--checkpoint", type=parse_checkpoint, action="append", required=True,
                   metavar="[LABEL=]PATH", help="a policy (repeat for several)")
    p.add_argument("--motions", nargs="+", choices=MOTIONS, default=list(MOTIONS), help="target motions (both)")
    p.add_argument("--episodes", type=int, default=256, help="episodes per motion and policy (256)")
    p.add_argument("--steps", type=int, default=1500, help="control steps per episode (1500: 15 s)")
    p.add_argument("--settle-s", type=float, default=1.0, help="seconds at the start left unscored (1.0)")
    p.add_argument("--seed", type=int, default=4242, help="seed of the episodes, the same for every policy")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.steps < 2 or not 0 <= args.settle_s < args.steps * 0.01:
        p.error("--episodes >= 1, --steps >= 2 and 0 <= --settle-s < the episode's length are needed")

    from snntd3_jax.files import CheckpointError
    from snntd3_jax.policy.loader import load_policy

    rows = []
    for label, path in args.checkpoint:
        try:
            policy = load_policy(path)
        except CheckpointError as err:
            print(f"following.py: error: {err}", file=sys.stderr)
            return 2
        for motion in args.motions:
            errors = tracking_errors(policy, motion, args.episodes, args.steps, args.seed)
            row = {"policy": label, "motion": motion,
                   **summarise(errors, round(args.settle_s / 0.01), policy.config.env.success_radius)}
            rows.append(row)
            print(f"  {label} {motion}: error median {row['error_mm_median']:.2f} mm, p95 {row['error_mm_p95']:.1f} mm, "
                  f"within 5 mm {row['within_radius_share']:.3f}", file=sys.stderr, flush=True)
    results = {"checkpoints": {label: str(path) for label, path in args.checkpoint}, "episodes": args.episodes,
               "steps": args.steps, "settle_s": args.settle_s, "seed": args.seed, "rows": rows, "host": platform.node()}
    show_and_save(results, render_markdown, args.json)
    return 0


def render_markdown(data: dict) -> str:
    """One row per policy and motion: the tracking error and the share of time within the radius."""
    rows = [[r["policy"], r["motion"], fixed(r["error_mm_median"], ".2f", " mm"), fixed(r["error_mm_p95"], ".1f", " mm"),
             fixed(r["within_radius_share"], ".3f")] for r in data["rows"]]
    table = markdown_table(["policy", "target motion", "tracking error, median", "p95", "share of time within 5 mm"],
                           rows, align="llrrr")
    return (f"{table}\n\n{data['episodes']} MJX episodes of {data['steps'] / 100:g} s per motion and policy (seed "
            f"{data['seed']}), the first {data['settle_s']:g} s unscored.")


if __name__ == "__main__":
    sys.exit(main())
