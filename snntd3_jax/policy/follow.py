"""``evaluate.py --imu``: the trained actor follows a human arm's orientation on classic MuJoCo."""

from __future__ import annotations

import json
import sys

from snntd3_jax.files import jsonable
from snntd3_jax.policy.loader import Policy


def csv_options(args):
    """``CsvOptions`` from the CLI's --imu-* options (ValueError for a malformed --imu-columns)."""
    from snntd3_jax.imu.io import CsvOptions, parse_columns

    columns = parse_columns(args.imu_columns) if getattr(args, "imu_columns", None) else None
    return CsvOptions(
        time_unit=args.imu_time_unit, gyro_unit=args.imu_gyro_unit, acc_unit=args.imu_acc_unit,
        quat_order=args.quat_order, columns=columns,
    )  # fmt: skip


def prepare_stream(args, radius):
    """(recording, stream, holds, source text); raises ImuFormatError for anything wrong with the input."""
    from snntd3_jax.imu import imu_targets, load_recording, synthetic_recording

    kwargs = dict(radius=radius, method=args.orientation, calibration=args.calibration)
    if args.imu == "synthetic":
        recording, truth = synthetic_recording(seed=args.seed)
        stream = imu_targets(recording, **kwargs)
        return recording, stream, truth.holds, f"synthetic (seed {args.seed}, holds from the generator)"
    recording = load_recording(args.imu, fmt=args.imu_format, options=csv_options(args))
    stream = imu_targets(recording, **kwargs)
    return recording, stream, stream.holds, f"{args.imu} (holds found by low angular rate)"


def run_imu_evaluation(policy: Policy, args) -> int:
    """Replays the IMU stream named by ``args.imu`` under ``policy``; returns the exit code."""
    from snntd3_jax.imu import ImuFormatError, plot_replay, replay
    from snntd3_jax.imu.mapping import DEFAULT_RADIUS

    radius = DEFAULT_RADIUS if args.radius is None else args.radius
    try:
        recording, stream, holds, source = prepare_stream(args, radius)
    except (ImuFormatError, OSError) as err:
        text = str(err) if isinstance(err, ImuFormatError) else f"{args.imu}: {err.strerror or err}"
        print(f"evaluate.py: error: {text}", file=sys.stderr)
        return 2
    except (ValueError, ArithmeticError, IndexError) as err:  # a defect we did not foresee: still one line
        reason = " ".join(str(err).split()) or type(err).__name__
        print(f"evaluate.py: error: {args.imu}: cannot be used ({type(err).__name__}: {reason[:160]})", file=sys.stderr)
        return 2
    if recording.layout:
        print(recording.layout)
    print(stream.calibration.description)
    for note in stream.notes:
        print(f"trials: {note}")

    act = policy.numpy_policy() if args.policy_impl == "numpy" else policy
    result = replay(act, stream.t, stream.targets, holds, video_path=args.video)
    summary = {
        "checkpoint": str(args.checkpoint),
        "imu": source,
        "actor": policy.config.network.actor,
        "policy_impl": args.policy_impl,
        "radius_m": radius,
        "orientation": stream.orientation,
        **result.summary(),
        "calibration": stream.calibration.summary(),
    }
    if recording.layout:
        summary["units"] = recording.layout
    if stream.notes:
        summary["trial_notes"] = list(stream.notes)
    if recording.warnings:
        summary["recording_warnings"] = list(recording.warnings)
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if isinstance(value, dict) or key in ("units", "trial_notes"):  # printed above
            continue
        text = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")
    if args.plot:
        plot_replay(result, args.plot)
    if args.json:  # its folder made by evaluate.py's output check
        args.json.write_text(json.dumps(jsonable(summary), indent=2) + "\n")
    return 0
