"""``evaluate.py``: evaluate a trained actor on fresh random targets (MJX or classic MuJoCo), or
following an IMU.

    python evaluate.py --checkpoint checkpoints/reacher3d_snn
    python evaluate.py --checkpoint runs/snn_seed0 --backend classic --episodes 100
    python evaluate.py --checkpoint checkpoints/reacher3d_snn --imu synthetic --plot imu.png

Prints, and writes to --json, the success rates (reached: within the radius at some step;
held: within it over the last 50 steps; docs/task.md) or those of the IMU replay, and the
execution time of one action (batch 1) on the device the policy runs on.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from snntd3_jax.cli.live import add_live_options, check_live_options, is_live
from snntd3_jax.cli.parsing import OneLineParser, in_range
from snntd3_jax.config import ARM_REACH_M, FLOAT32_MAX, INT32_MAX

PROG = "evaluate.py"
MAX_EPISODES = 1_000_000  # random-target episodes run side by side on MJX: more cannot fit a device


def _at_least(kind: type, low, strict: bool = False, high=None):
    """An argparse type: a finite ``kind`` that is >= ``low`` (> with ``strict``) and at most ``high``."""
    return in_range(kind, low, high, strict_low=strict)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, required=True, help="policy directory, run directory or one checkpoint step")
    p.add_argument("--episodes", type=_at_least(int, 1, high=MAX_EPISODES), default=1000, help="random-target episodes (default: 1000)")
    p.add_argument("--seed", type=_at_least(int, 0, high=INT32_MAX), default=12345, help="seed of the evaluation targets (default: 12345, never a training seed's)")
    p.add_argument("--backend", choices=("mjx", "classic"), default="mjx", help="physics for random targets (default: mjx)")
    p.add_argument("--policy-impl", choices=("jax", "numpy"), default="numpy",
                   help="classic backend and IMU replay: the plain numpy forward pass (default, fastest at batch 1 on a CPU) or JAX")
    p.add_argument("--start-poses", choices=("task", "wide", "elbow_up", "trap"), default="task",  # envs.task.START_POSES
                   help="random targets: start poses, the task's, bent ones over most of the joint ranges, or for half "
                        "the episodes the elbow-up pose nearest the target (default: task)")
    p.add_argument("--success-radius", type=_at_least(float, 0.0, strict=True, high=FLOAT32_MAX), default=None, help="success radius in metres (default: the one trained for)")
    p.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    p.add_argument("--imu", default=None, metavar="{synthetic|PATH|lsl:NAME|lsl:type=TYPE}",
                   help="follow an IMU stream instead of random targets: a recording, or live from a Lab Streaming Layer stream")
    p.add_argument("--imu-format", choices=("auto", "myo", "si", "myo-capture", "broad"), default="auto",
                   help="format of --imu PATH (default: auto; myo-capture: Myo Data Capture's gyro-/accelerometer-/orientation-*.csv set)")
    p.add_argument("--calibration", type=_calibration, default="auto", metavar="{auto|rest|start:SECONDS|none}",
                   help="IMU mode: reference pose and gyroscope bias from the first rest, else the stillest window (auto, default); "
                        "the first rest or an error (rest); the first SECONDS; or the first sample and no bias (none)")
    p.add_argument("--orientation", choices=("kalman", "complementary", "vqf", "device"), default="kalman",
                   help="IMU mode: orientation by the Kalman (default) or complementary filter, the vqf package, or the recording's own quaternion (device)")
    p.add_argument("--imu-time-unit", choices=("auto", "s", "ms", "us", "ns"), default="auto", help="IMU CSV timestamps (default: detected)")
    p.add_argument("--imu-gyro-unit", choices=("auto", "rad/s", "deg/s", "raw"), default="auto",
                   help="IMU CSV gyroscope; raw: Myo integers, 1/16 deg/s (default: detected)")
    p.add_argument("--imu-acc-unit", choices=("auto", "m/s2", "g", "raw"), default="auto",
                   help="IMU CSV accelerometer; raw: Myo integers, 1/2048 g (default: detected)")
    p.add_argument("--quat-order", choices=("auto", "wxyz", "xyzw"), default="auto",
                   help="IMU CSV quaternion order where the column names do not say (default: detected from gravity)")
    p.add_argument("--imu-columns", default=None, metavar="ROLES",
                   help="IMU CSV columns by role, for header-less or unusual files, e.g. t,qw,qx,qy,qz,ax,ay,az,gx,gy,gz (- skips one)")
    p.add_argument("--radius", type=_at_least(float, 0.0, strict=True, high=ARM_REACH_M), default=None, help="IMU mode: distance of the target from the shoulder, m (default: mid-shell, 0.135)")
    p.add_argument("--plot", type=Path, default=None, help="IMU mode: plot of target, fingertip and error over time")
    p.add_argument("--video", type=Path, default=None, help="IMU mode: offscreen video of the replay")
    add_live_options(p)
    return p


def _calibration(text: str) -> str:
    from snntd3_jax.imu.calibration import parse_calibration

    try:
        parse_calibration(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return text


def _check_imu_options(args) -> str | None:
    """The problem with the IMU options, one line, or None."""
    if args.imu_columns and not is_live(args):  # a live stream's columns: check_live_options
        from snntd3_jax.imu.io import parse_columns

        try:
            parse_columns(args.imu_columns)
        except ValueError as err:
            return f"--imu-columns: {err}"
    if args.orientation == "vqf":
        import importlib.util

        if importlib.util.find_spec("vqf") is None:
            return "--orientation vqf needs the optional package vqf: pip install vqf (or pip install -e '.[reference]')"
    return None


def _check_outputs(args) -> str | None:
    """The problem with an output path (--json, --plot, --video), one line, or None; checked
    before anything is evaluated, so that no result is lost to a path that cannot be written."""
    from snntd3_jax.paths import file_problem

    for option, path in (("--json", args.json), ("--plot", args.plot), ("--video", args.video)):
        if path is not None and (problem := file_problem(path)):
            return f"{option}: {problem}"
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    for problem in (_check_outputs(args), args.imu is not None and _check_imu_options(args), check_live_options(args)):
        if problem:
            print(f"{PROG}: error: {problem}", file=sys.stderr)
            return 2
    if args.video is not None:
        os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; must precede `import mujoco`
    from snntd3_jax.training import runtime
    from snntd3_jax.files import CheckpointError
    from snntd3_jax.policy.loader import load_policy

    runtime.configure("highest", compilation_cache=True)
    try:
        policy = load_policy(args.checkpoint)
    except CheckpointError as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    if args.imu is not None:
        from snntd3_jax.policy.follow import run_imu_evaluation

        return run_imu_evaluation(policy, args)
    results = evaluate_random_targets(policy, args)
    print_results(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


def evaluate_random_targets(policy, args) -> dict:
    import jax
    import numpy as np

    from envs import Reacher3D, Reacher3DEnv
    from snntd3_jax.policy.energy import energy_report
    from snntd3_jax.policy.evaluation import evaluate_classic, evaluate_mjx, time_policy, visited_observations

    radius = args.success_radius or policy.config.env.success_radius
    env = Reacher3D(episode_length=policy.config.env.episode_length, success_radius=radius, start_poses=args.start_poses)
    # the energy proxy (and, on MJX, the timing) over states the policy visits on this seed's targets
    observations = visited_observations(
        env, policy.apply, min(args.episodes, 1000), min(100, policy.config.env.episode_length), args.seed
    )
    if args.backend == "mjx":
        key = jax.random.PRNGKey(args.seed)
        run = jax.jit(lambda params, k: evaluate_mjx(env, lambda obs: policy.module.apply(params, obs, policy.neuron), k, args.episodes))
        metrics = jax.device_get(run(policy.params, key))
        call_s = time_policy(lambda obs: policy.apply(obs), observations, jax.block_until_ready)
        device = jax.devices()[0].device_kind
    else:
        act = policy.numpy_policy() if args.policy_impl == "numpy" else policy
        classic = Reacher3DEnv(episode_length=policy.config.env.episode_length, success_radius=radius, start_poses=args.start_poses)
        metrics, call_s = evaluate_classic(act, args.seed, args.episodes, classic)
        device = "cpu (numpy)" if args.policy_impl == "numpy" else jax.devices()[0].device_kind
    energy = energy_report(policy, observations)
    results = {
        "checkpoint": str(args.checkpoint),
        "backend": args.backend,
        "actor": policy.config.network.actor,
        "seed": args.seed,
        "start_poses": args.start_poses,
        "success_radius_m": radius,
        **metrics.summary(),
        "exec_time_ms_median": float(np.median(call_s) * 1e3),
        "exec_time_ms_p95": float(np.percentile(call_s, 95) * 1e3),
        "exec_device": device,
        **{k if k.startswith("energy") else f"energy_{k}": v for k, v in energy.items() if not isinstance(v, (list, dict))},
    }
    return results


def print_results(results: dict) -> None:
    width = max(len(k) for k in results)
    for key, value in results.items():
        text = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")


