#!/usr/bin/env python3
"""High targets from the elbow-up posture: does a policy change posture to reach them?

The holds that the released SAN fails on synthetic IMU streams have their targets near the
top of the stream's range (58-60 degrees of elevation at 0.135 m), and in each the arm sits
with the elbow bent up and the shoulder at its joint limit. Above about 56.5 degrees that
posture cannot reach the target; the arm must swing into another one. This script puts the
arm there directly: for each target (elevation x azimuth, at ``--radius``) it starts the
classic ``Reacher3D-v0`` from

- ``elbow_up``: the pose nearest the target with the elbow bent up (elbow >= 0) and the arm's
  plane through the target, within the joint limits (``envs.task.elbow_up_qpos``; the posture
  of the failed holds);
- ``rest``: the middle of the task's start poses, turned towards the target (control);

and runs each policy for ``--steps`` control steps. A target counts as reached when the
fingertip comes within the success radius, and as held after HOLD_STEPS steps in a row there.

    python benchmarks/posture_trap.py --checkpoint release=checkpoints/reacher3d_snn --json out.json
    python benchmarks/posture_trap.py --checkpoint release=checkpoints/reacher3d_snn \\
        --brax-ppo ppo=runs/peers/brax_ppo.policy.npz --json out.json    # peers.py's PPO, the extra brax
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
from pathlib import Path

import numpy as np

from benchmarks._tables import fixed, markdown_table, show_and_save

DEFAULT_ELEVATIONS = (50.0, 55.0, 57.0, 58.5, 60.0)
STARTS = ("elbow_up", "rest")


def rest_pose(target):
    """The middle of the task's start poses, turned towards ``target``."""
    from envs import task

    rel = np.asarray(target, dtype=np.float64) - np.asarray(task.SHOULDER)
    return np.array([math.atan2(rel[1], rel[0]), sum(task.START_SHOULDER) / 2, sum(task.START_ELBOW) / 2])


def target_at(elevation_deg: float, azimuth: float, radius: float):
    from envs import task

    el = math.radians(elevation_deg)
    return np.asarray(task.SHOULDER) + radius * np.array(
        [math.cos(el) * math.cos(azimuth), math.cos(el) * math.sin(azimuth), math.sin(el)])


def run_episode(env, policy, qpos, target, steps: int) -> dict:
    """One episode from ``qpos`` at rest: closest approach, first step within the radius, held."""
    obs = env.reset_to(qpos, np.zeros(3), target)
    closest, first, held_at = math.inf, None, None
    for t in range(steps):
        obs, _, terminated, _, info = env.step(policy(obs))
        closest = min(closest, info["distance"])
        if first is None and info["distance"] < env.success_radius:
            first = t
        if held_at is None and info["held"]:
            held_at = t
        if terminated:
            break
    return {"closest_mm": 1e3 * closest, "first_within_step": first, "held_step": held_at}


def summarise(episodes: list[dict], control_dt: float) -> dict:
    reached = [e for e in episodes if e["first_within_step"] is not None]
    return {
        "episodes": len(episodes),
        "reached": len(reached),
        "held": sum(e["held_step"] is not None for e in episodes),
        "closest_mm_median": float(np.median([e["closest_mm"] for e in episodes])),
        "first_within_s_median": (float(np.median([e["first_within_step"] for e in reached])) * control_dt
                                  if reached else None),
    }


def parse_checkpoint(text: str) -> tuple[str, Path]:
    label, sep, path = text.partition("=")
    if not sep:
        label, path = Path(text).name, text
    if not label or not path:
        raise argparse.ArgumentTypeError(f"expected LABEL=PATH or PATH, got {text!r}")
    return label, Path(path)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--checkpoint", type=parse_checkpoint, action="append", default=[],
                   metavar="[LABEL=]PATH", help="a policy (repeat for several)")
    p.add_argument("--brax-ppo", type=parse_checkpoint, action="append", default=[], metavar="[LABEL=]FILE",
                   help="a Brax PPO policy that peers.py wrote (its .policy.npz; the extra brax)")
    p.add_argument("--elevations", type=float, nargs="+", default=list(DEFAULT_ELEVATIONS),
                   help=f"target elevations, degrees ({' '.join(f'{e:g}' for e in DEFAULT_ELEVATIONS)})")
    p.add_argument("--azimuths", type=int, default=8, help="targets per elevation, evenly around the base (8)")
    p.add_argument("--radius", type=float, default=None, help="target distance from the shoulder, m "
                   "(default: the IMU replay's, 0.135)")
    p.add_argument("--steps", type=int, default=300, help="control steps per episode (300: 3 s)")
    p.add_argument("--json", type=Path, default=None, help="write the results here")
    args = p.parse_args(argv)
    if not args.checkpoint and not args.brax_ppo:
        p.error("give at least one --checkpoint or --brax-ppo")
    if args.azimuths < 1 or args.steps < 1:
        p.error("--azimuths and --steps must be >= 1")
    if any(not -90 < e < 90 for e in args.elevations):
        p.error("--elevations must be between -90 and 90 degrees")

    from envs import task
    from envs.classic import Reacher3DEnv
    from snntd3_jax.files import CheckpointError, first_line
    from snntd3_jax.imu.mapping import DEFAULT_RADIUS
    from snntd3_jax.policy.loader import load_policy

    radius = DEFAULT_RADIUS if args.radius is None else args.radius
    if not task.TARGET_R_MIN <= radius <= task.REACH:
        p.error(f"--radius must be within {task.TARGET_R_MIN}-{task.REACH} m")
    policies = {}
    for label, path in args.checkpoint:
        try:
            policies[label] = load_policy(path).numpy_policy()
        except CheckpointError as err:
            print(f"posture_trap.py: error: {err}", file=sys.stderr)
            return 2
    for label, path in args.brax_ppo:
        try:
            from benchmarks.brax_policy import load_ppo_policy

            policies[label] = load_ppo_policy(path)
        except (ImportError, OSError, ValueError) as err:
            print(f"posture_trap.py: error: --brax-ppo {path}: {first_line(err)}", file=sys.stderr)
            return 2

    env = Reacher3DEnv()
    azimuths = [2 * math.pi * k / args.azimuths - math.pi for k in range(args.azimuths)]
    rows, poses = [], []
    for elevation in args.elevations:
        targets = [target_at(elevation, az, radius) for az in azimuths]
        up_poses = [task.elbow_up_qpos(t, np) for t in targets]
        misses = [np.linalg.norm(task.forward_kinematics(q, np)[1] - t) for q, t in zip(up_poses, targets)]
        poses.append({"elevation_deg": elevation, "elbow_up_qpos": [round(float(x), 4) for x in up_poses[0]],
                      "elbow_up_start_mm": 1e3 * float(np.median(misses))})
        for label, policy in policies.items():
            for start in STARTS:
                starts = up_poses if start == "elbow_up" else [rest_pose(t) for t in targets]
                episodes = [run_episode(env, policy, q, t, args.steps) for q, t in zip(starts, targets)]
                rows.append({"policy": label, "start": start, "elevation_deg": elevation, **summarise(episodes, task.CONTROL_DT)})
                print(f"  {label} {start} {elevation:g} deg: reached {rows[-1]['reached']}/{len(episodes)}, "
                      f"held {rows[-1]['held']}", file=sys.stderr, flush=True)
    results = {
        "checkpoints": {label: str(path) for label, path in args.checkpoint + args.brax_ppo},
        "radius_m": radius, "azimuths": args.azimuths, "steps": args.steps, "control_dt_s": task.CONTROL_DT,
        "success_radius_m": env.success_radius, "hold_steps": task.HOLD_STEPS,
        "shoulder_range": [-task.SHOULDER_LIMIT, task.SHOULDER_LIMIT], "poses": poses, "rows": rows, "host": platform.node(),
    }
    show_and_save(results, render_markdown, args.json)
    return 0


def render_markdown(s: dict) -> str:
    """Per policy, start posture and elevation: targets reached and held, closest approach."""
    head = (f"Targets at {1e3 * s['radius_m']:.0f} mm from the shoulder, {s['azimuths']} azimuths per elevation, "
            f"{s['steps']} steps ({s['steps'] * s['control_dt_s']:g} s) from rest in each posture; classic MuJoCo. "
            f"`elbow_up`: the nearest pose with the elbow bent up, shoulder range {s['shoulder_range'][0]:g} to "
            f"{s['shoulder_range'][1]:g} rad; `rest`: the middle of the task's start poses.")
    poses = markdown_table(["elevation", "elbow-up pose nearest the target (yaw, shoulder, elbow; first azimuth)",
                            "its distance to the target"],
                           [[f"{q['elevation_deg']:g} deg", ", ".join(f"{x:.2f}" for x in q["elbow_up_qpos"]),
                             fixed(q["elbow_up_start_mm"], ".1f", " mm")] for q in s["poses"]], "lrr")
    table = markdown_table(
        ["policy", "start", "elevation", "reached", "held", "closest approach, median", "first within, median"],
        [[f"`{r['policy']}`", r["start"], f"{r['elevation_deg']:g} deg", f"{r['reached']}/{r['episodes']}",
          f"{r['held']}/{r['episodes']}", fixed(r["closest_mm_median"], ".1f", " mm"),
          fixed(r["first_within_s_median"], ".2f", " s")] for r in s["rows"]], "lllrrrr")
    return "\n\n".join([head, poses, table])


if __name__ == "__main__":
    sys.exit(main())
