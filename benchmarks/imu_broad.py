"""Orientation error of the IMU fusion on the BROAD trials, gyroscope + accelerometer at 50 Hz.

    python benchmarks/imu_broad.py DATA_DIR [--rate 50] [--methods kalman,complementary,vqf] [--json broad.json]

For each BROAD HDF5 trial in DATA_DIR (BROAD, Laidig et al., Data 2021, CC BY 4.0),
the 285.714 Hz IMU data are decimated to ``--rate`` Hz in two ways: "point" (the signals
interpolated at the new sample times, no low-pass, so vibration aliases) and "mean" (each
sample the mean over its period, as a sensor with an averaging filter reports). The optical
ground truth is taken at the same times. Each method sees only the gyroscope and the
accelerometer; the score is the RMS angle of the error quaternion over the ``movement``
samples after removing one constant heading offset (the circular mean of the heading error),
as the BROAD authors score 6-D filters. ``opt_quat`` and the IMU share one frame in BROAD
(the IMU-to-marker alignment is applied in the files): the errors below, about 1.5 degrees
with nothing but a heading offset removed, would be impossible otherwise.

Prints one markdown table per decimation, per trial and the mean, in degrees (``--json``
writes them). ``vqf`` runs
only when the optional vqf package is installed. The five trials shipped with the project
are tuning data: the filter defaults were chosen on them.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._tables import markdown_table, show_and_save
from snntd3_jax.imu import estimate_orientation, load_recording
from snntd3_jax.imu.metrics import rms_error_deg
from snntd3_jax.imu.recording import resample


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


KINDS = {"point": "point samples, no low-pass", "mean": "each sample the mean over its period"}


def render_markdown(data: dict) -> str:
    """Per trial and method, the RMS orientation error in degrees; the mean of each method (the JSON of main)."""
    methods = data["methods"]
    parts = []
    for kind, block in data["decimations"].items():
        if not block.get("rows"):
            parts.append(f"{KINDS.get(kind, kind)}: mean " + ", ".join(f"{m} {block['mean'][m]:.2f}" for m in methods)
                         + " degrees.")
            continue
        rows = [[r["trial"], r.get("samples"), *(f"{r[m]:.2f}" for m in methods)] for r in block["rows"]]
        rows.append(["**mean (degrees)**", None, *(f"**{block['mean'][m]:.2f}**" for m in methods)])
        parts.append(f"At {data['rate_hz']:g} Hz, {KINDS.get(kind, kind)}:\n\n"
                     + markdown_table(["trial", "scored samples", *methods], rows, "lr" + "r" * len(methods)))
    return "\n\n".join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_dir", help="folder of BROAD .hdf5 trials")
    parser.add_argument("--rate", type=float, default=50.0, help="decimated rate, Hz")
    parser.add_argument("--methods", default=None, help="comma-separated; default kalman,complementary[,vqf]")
    parser.add_argument("--decimation", choices=("point", "mean", "both"), default="both")
    parser.add_argument("--json", type=Path, default=None, help="also write the scores to this JSON file")
    args = parser.parse_args(argv)

    data_dir = Path(args.data_dir)
    files = sorted(data_dir.glob("*.hdf5"))
    if not files:
        print(f"error: no .hdf5 files in {data_dir}", file=sys.stderr)
        return 1
    methods = args.methods.split(",") if args.methods else ["kalman", "complementary"] + (["vqf"] if have_vqf() else [])
    kinds = {"point": ["point"], "mean": ["mean"], "both": ["point", "mean"]}[args.decimation]
    results = {"rate_hz": args.rate, "methods": methods, "trials": [f.name for f in files], "decimations": {}}
    for kind in kinds:
        rows = [score_trial(f, args.rate, kind == "mean", methods) for f in files]
        results["decimations"][kind] = {"rows": rows, "mean": {m: float(np.mean([r[m] for r in rows])) for m in methods}}
        seconds = {m: sum(r[f"{m}_s"] for r in rows) for m in methods}
        print("run time, s: " + ", ".join(f"{m} {s:.1f}" for m, s in seconds.items()))
    print("RMS orientation error, degrees, one constant heading offset removed\n")
    show_and_save(results, render_markdown, args.json)
    if not have_vqf():
        print("(vqf not installed: pip install vqf for the reference column)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
