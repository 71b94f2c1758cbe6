"""``evaluate.py --imu``: the trained actor follows a human arm's orientation on classic MuJoCo."""

from __future__ import annotations

import json
import sys

from snntd3_jax.checkpoint import jsonable
from snntd3_jax.policy import Policy


def run_imu_evaluation(policy: Policy, args) -> int:
    """Replays the IMU stream named by ``args.imu`` under ``policy``; returns the exit code."""
    from snntd3_jax.imu import ImuFormatError, imu_targets, load_recording, plot_replay, replay, synthetic_recording
    from snntd3_jax.imu.mapping import DEFAULT_RADIUS

    radius = DEFAULT_RADIUS if args.radius is None else args.radius

    try:
        if args.imu == "synthetic":
            recording, truth = synthetic_recording(seed=args.seed)
            stream = imu_targets(recording, radius=radius)
            holds, source = truth.holds, f"synthetic (seed {args.seed}, holds from the generator)"
        else:
            recording = load_recording(args.imu, fmt=args.imu_format)
            stream = imu_targets(recording, radius=radius)
            holds, source = stream.holds, f"{args.imu} (holds found by low angular rate)"
    except (ImuFormatError, OSError) as err:
        print(f"evaluate.py: error: {err}", file=sys.stderr)
        return 2
    if len(holds) == 0:
        print(f"evaluate.py: error: {args.imu}: no hold of at least 0.5 s found after the calibration rest", file=sys.stderr)
        return 2

    act = policy.numpy_policy() if args.policy_impl == "numpy" else policy
    result = replay(act, stream.t, stream.targets, holds, video_path=args.video)
    summary = {
        "checkpoint": str(args.checkpoint),
        "imu": source,
        "actor": policy.config.actor,
        "policy_impl": args.policy_impl,
        "radius_m": radius,
        **result.summary(),
    }
    if recording.warnings:
        summary["recording_warnings"] = list(recording.warnings)
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        text = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")
    if args.plot:
        plot_replay(result, args.plot)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    return 0
