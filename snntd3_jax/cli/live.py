"""evaluate.py's options for following a live stream (``--imu lsl:NAME``), and their checks."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

LSL_PREFIX = "lsl:"
VIEW_AUTO = "auto"  # --view without a path: a window where there is a display, else DEFAULT_VIEW_VIDEO
DEFAULT_VIEW_VIDEO = Path("imu_view.mp4")


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def add_live_options(p: argparse.ArgumentParser) -> None:
    """--view, --lsl-timeout and --lsl-scope."""
    p.add_argument("--view", nargs="?", const=VIEW_AUTO, default=None, type=lambda s: s if s == VIEW_AUTO else Path(s),
                   metavar="VIDEO",
                   help="live stream: show the arm, the target and the IMU's orientation as it runs: MuJoCo's viewer where "
                        f"there is a display, else (or given VIDEO) a video written as it goes (default {DEFAULT_VIEW_VIDEO})")
    p.add_argument("--lsl-timeout", type=_seconds, default=5.0, metavar="SECONDS",
                   help="live stream: how long to wait for the stream to appear, for a sample, or for a closed stream "
                        "to come back before stopping (default: 5)")
    p.add_argument("--lsl-scope", choices=("machine", "network"), default="machine",
                   help="live stream: find streams on this computer only (default) or, by LSL's multicast, on the local network")


def is_live(args) -> bool:
    return str(getattr(args, "imu", None) or "").startswith(LSL_PREFIX)


def check_live_options(args) -> str | None:
    """The problem with the live options, one line, or None (pylsl missing is one: it says how to install it)."""
    if not is_live(args):
        return "--view follows a live stream (--imu lsl:NAME); a file replay writes --video" if args.view is not None else None
    from snntd3_jax.imu.channels import parse_stream_columns
    from snntd3_jax.imu.lsl import LslUnavailable, parse_source, require_pylsl
    from snntd3_jax.paths import file_problem

    try:
        parse_source(args.imu)
        if args.imu_columns:
            parse_stream_columns(args.imu_columns)
        require_pylsl()
    except ValueError as err:
        return f"--imu-columns: {err}" if "column" in str(err) else f"--imu {args.imu}: {err}"
    except LslUnavailable as err:
        return str(err)
    if isinstance(args.view, Path) and (problem := file_problem(args.view)):
        return f"--view: {problem}"
    return None
