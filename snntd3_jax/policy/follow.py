"""``evaluate.py --imu``: the trained actor follows a human arm's orientation on classic MuJoCo,
from a recording (replayed) or from a live Lab Streaming Layer stream (``--imu lsl:NAME``)."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

from snntd3_jax.files import jsonable, write_text_atomic
from snntd3_jax.policy.loader import Policy

PROG = "evaluate.py"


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


def _error(text: str) -> int:
    print(f"{PROG}: error: {text}", file=sys.stderr)
    return 2


def run_imu_evaluation(policy: Policy, args) -> int:
    """Replays the IMU stream named by ``args.imu`` under ``policy`` (or follows it live); returns the exit code."""
    if str(args.imu).startswith("lsl:"):
        return run_live_evaluation(policy, args)
    from snntd3_jax.imu import ImuFormatError, replay
    from snntd3_jax.imu.mapping import DEFAULT_RADIUS

    radius = DEFAULT_RADIUS if args.radius is None else args.radius
    try:
        recording, stream, holds, source = prepare_stream(args, radius)
    except (ImuFormatError, OSError) as err:
        return _error(str(err) if isinstance(err, ImuFormatError) else f"{args.imu}: {err.strerror or err}")
    except (ValueError, ArithmeticError, IndexError) as err:  # a defect we did not foresee: still one line
        reason = " ".join(str(err).split()) or type(err).__name__
        return _error(f"{args.imu}: cannot be used ({type(err).__name__}: {reason[:160]})")
    if recording.layout:
        print(recording.layout)
    print(stream.calibration.description)
    for note in stream.notes:
        print(f"trials: {note}")

    result = replay(_actor(policy, args), stream.t, stream.targets, holds, video_path=args.video)
    summary = summarize(policy, args, source, radius, stream, result)
    if recording.layout:
        summary["units"] = recording.layout
    if recording.warnings:
        summary["recording_warnings"] = list(recording.warnings)
    report(summary, result, args)
    return 0


def _actor(policy: Policy, args):
    return policy.numpy_policy() if args.policy_impl == "numpy" else policy


def summarize(policy: Policy, args, source: str, radius: float, stream, result) -> dict:
    """The results JSON of an IMU run: what ran, the replay's figures, the calibration and trial notes."""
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
    if stream.notes:
        summary["trial_notes"] = list(stream.notes)
    return summary


def report(summary: dict, result, args) -> None:
    """Prints the scalar figures and writes --plot and --json, each atomically (a reader sees the old file or the new)."""
    width = max(len(k) for k in summary)
    for key, value in summary.items():
        if isinstance(value, dict) or key in ("units", "trial_notes", "live"):  # printed above
            continue
        text = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"{key:<{width}}  {text}")
    if args.plot:
        from snntd3_jax.files import write_bytes_atomic
        from snntd3_jax.imu import plot_replay

        buffer = io.BytesIO()
        plot_replay(result).savefig(buffer, format=Path(args.plot).suffix.lstrip(".") or "png", dpi=110)
        write_bytes_atomic(args.plot, buffer.getvalue())
    if args.json:  # its folder made by evaluate.py's output check
        write_text_atomic(args.json, json.dumps(jsonable(summary), indent=2) + "\n")


def live_config(args):
    """The ``LiveConfig`` of evaluate.py's options for ``--imu lsl:...``."""
    from snntd3_jax.cli.live import DEFAULT_VIEW_VIDEO, VIEW_AUTO
    from snntd3_jax.imu.channels import parse_stream_columns
    from snntd3_jax.imu.io import CsvOptions
    from snntd3_jax.imu.live import LiveConfig
    from snntd3_jax.imu.lsl import parse_source
    from snntd3_jax.imu.mapping import DEFAULT_RADIUS
    from snntd3_jax.imu.view import has_display

    view, view_path = None, None
    if args.view is not None:
        window = args.view == VIEW_AUTO and has_display()
        view, view_path = ("window", None) if window else ("video", DEFAULT_VIEW_VIDEO if args.view == VIEW_AUTO else args.view)
    return LiveConfig(
        query=parse_source(args.imu), timeout_s=args.lsl_timeout, method=args.orientation, calibration=args.calibration,
        radius=DEFAULT_RADIUS if args.radius is None else args.radius,
        columns=parse_stream_columns(args.imu_columns) if args.imu_columns else None,
        units=CsvOptions(gyro_unit=args.imu_gyro_unit, acc_unit=args.imu_acc_unit, quat_order=args.quat_order),
        scope=args.lsl_scope, view=view, view_path=None if view_path is None else str(view_path),
        video_path=None if args.video is None else str(args.video),
    )  # fmt: skip


def run_live_evaluation(policy: Policy, args) -> int:
    """Follows the live stream ``args.imu`` (lsl:NAME or lsl:type=TYPE) until it ends, Ctrl-C or
    SIGTERM; then writes what a file replay writes, with the live figures under "live"."""
    from snntd3_jax.imu import ImuFormatError
    from snntd3_jax.imu.live import StopFlag, follow_stream, stop_on_signals
    from snntd3_jax.imu.lsl import LslUnavailable

    config = live_config(args)
    with stop_on_signals(StopFlag()) as stop:  # until the files are written: a second Ctrl-C loses nothing
        try:
            live = follow_stream(_actor(policy, args), config, stop, say=lambda line: print(line, flush=True))
        except (ImuFormatError, LslUnavailable) as err:
            return _error(str(err))
        except (ValueError, ArithmeticError, IndexError, OSError) as err:  # a defect we did not foresee: still one line
            reason = " ".join(str(err).split()) or type(err).__name__
            return _error(f"{args.imu}: cannot be followed ({type(err).__name__}: {reason[:160]})")
        print(f"stopped: {live.live['stop_reason']}")
        for note in live.live["notes"]:
            print(f"stream: {note}")
        for note in live.stream.notes:
            print(f"trials: {note}")
        summary = summarize(policy, args, f"{config.query} (live; holds found by low angular rate)", config.radius,
                            live.stream, live.replay)  # fmt: skip
        summary["units"] = live.layout
        summary["live"] = live.live
        report(summary, live.replay, args)
        _print_live(live.live)
    return 0


def _print_live(live: dict) -> None:
    keys = ("latency_ms_p50", "latency_ms_p99", "age_ms_p50", "age_ms_p99", "real_time_factor", "lag_drift_ms")
    shown = [f"{k} {live[k]:.3f}" for k in keys if k in live]
    if shown:
        print("live: " + ", ".join(shown))
