"""Orientation error of the IMU fusion on the BROAD trials, gyroscope + accelerometer at 50 Hz.

    python benchmarks/imu_broad.py [DATA_DIR] [--rate 50] [--methods kalman,complementary,vqf]

For each BROAD HDF5 trial in DATA_DIR (default: ../shared/data/broad next to the repository),
the 285.714 Hz IMU data are decimated to ``--rate`` Hz in two ways: "point" (the signals
interpolated at the new sample times, no low-pass, so vibration aliases) and "mean" (each
sample the mean over its period, as a sensor with an averaging filter reports). The optical
ground truth is taken at the same times. Each method sees only the gyroscope and the
accelerometer; the score is the RMS angle of the error quaternion over the ``movement``
samples after removing one constant heading offset (the circular mean of the heading error),
as the BROAD authors score 6-D filters. ``opt_quat`` and the IMU share one frame in BROAD
(the IMU-to-marker alignment is applied in the files): the errors below, about 1.5 degrees
with nothing but a heading offset removed, would be impossible otherwise.

Prints one markdown table per decimation, per trial and the mean, in degrees. ``vqf`` runs
only when the optional vqf package is installed. The five trials shipped with the project
are tuning data: the filter defaults were chosen on them.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from snntd3_jax.imu import estimate_orientation, load_recording
from snntd3_jax.imu.metrics import rms_error_deg
from snntd3_jax.imu.recording import resample

DEFAULT_DIR = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "broad"


def have_vqf() -> bool:
    try:
        import vqf  # noqa: F401
    except ImportError:
        return False
    return True


def score_trial(path: Path, rate_hz: float, antialias: bool, methods) -> dict:
    rec = resample(load_recording(path, fmt="broad"), rate_hz, antialias=antialias)
    row = {"trial": path.stem, "samples": int(rec.movement.sum())}
    for method in methods:
        t0 = time.perf_counter()
        q = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, method=method)
        row[method] = rms_error_deg(q, rec.quat, rec.movement)
        row[f"{method}_s"] = time.perf_counter() - t0
    return row


def markdown(rows, methods, title) -> str:
    lines = [f"**{title}** (RMS orientation error, degrees, heading offset removed)", ""]
    lines.append("| trial | scored samples | " + " | ".join(methods) + " |")
    lines.append("| --- | ---: | " + " | ".join("---:" for _ in methods) + " |")
    for r in rows:
        lines.append(f"| {r['trial']} | {r['samples']} | " + " | ".join(f"{r[m]:.2f}" for m in methods) + " |")
    lines.append("| **mean** | | " + " | ".join(f"**{np.mean([r[m] for r in rows]):.2f}**" for m in methods) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_dir", nargs="?", default=str(DEFAULT_DIR), help="folder of BROAD .hdf5 trials")
    parser.add_argument("--rate", type=float, default=50.0, help="decimated rate, Hz")
    parser.add_argument("--methods", default=None, help="comma-separated; default kalman,complementary[,vqf]")
    parser.add_argument("--decimation", choices=("point", "mean", "both"), default="both")
    args = parser.parse_args(argv)

    data_dir = Path(args.data_dir)
    files = sorted(data_dir.glob("*.hdf5"))
    if not files:
        print(f"error: no .hdf5 files in {data_dir}", file=sys.stderr)
        return 1
    methods = args.methods.split(",") if args.methods else ["kalman", "complementary"] + (["vqf"] if have_vqf() else [])
    modes = {"point": [False], "mean": [True], "both": [False, True]}[args.decimation]
    for antialias in modes:
        rows = [score_trial(f, args.rate, antialias, methods) for f in files]
        kind = "mean over each period" if antialias else "point samples, no low-pass"
        print(markdown(rows, methods, f"BROAD at {args.rate:g} Hz, {kind}"))
        seconds = {m: sum(r[f"{m}_s"] for r in rows) for m in methods}
        print("\nrun time, s: " + ", ".join(f"{m} {s:.1f}" for m, s in seconds.items()) + "\n")
    if not have_vqf():
        print("(vqf not installed: pip install vqf for the reference column)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
