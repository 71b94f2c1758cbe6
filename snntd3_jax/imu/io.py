"""Readers and writers for IMU files: Myo CSV, a plain SI-unit CSV, and BROAD HDF5.

Formats (``fmt``):

- ``"myo"``: the CSV that common Myo armband recorders write, header
  ``index,timestamp,orientation_x,orientation_y,orientation_z,orientation_w,gyroscope_x,
  gyroscope_y,gyroscope_z,acceleration_x,acceleration_y,acceleration_z``, timestamp in
  microseconds, gyroscope in deg/s, acceleration in g, about 50 Hz with jittered timestamps.
  The armband's raw integers are quaternion * 16384, accelerometer * 2048 (g) and gyroscope
  * 16 (deg/s); its full scales are 2000 deg/s and 16 g. ``index`` and the four
  ``orientation_*`` columns (the armband's own estimate, in its own frame) are optional.
- ``"si"``: our plain CSV in SI units, header ``t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z`` and
  optionally ``quat_w,quat_x,quat_y,quat_z``; t in s, gyroscope in rad/s, accelerometer in
  m/s^2 (specific force, +9.81 upwards at rest). Columns may come in any order.
- ``"broad"``: an HDF5 trial of the BROAD dataset (Laidig et al., Data 6(7), 2021) with
  datasets ``imu_gyr`` (rad/s), ``imu_acc`` (m/s^2), optional ``opt_quat`` (optical ground
  truth, w, x, y, z, ENU) and ``movement``, and the attribute ``sampling_rate`` (Hz).
  Needs the optional package h5py.

In CSV files an empty field or ``nan`` is a missing value (bridged if short, see
``recording.from_samples``); any other text in a numeric field is an error.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np

from snntd3_jax.imu.recording import GRAVITY, ImuFormatError, Limits, Recording, from_samples

FORMATS = ("auto", "myo", "si", "broad")

MYO_COLUMNS = (
    "index",
    "timestamp",
    "orientation_x",
    "orientation_y",
    "orientation_z",
    "orientation_w",
    "gyroscope_x",
    "gyroscope_y",
    "gyroscope_z",
    "acceleration_x",
    "acceleration_y",
    "acceleration_z",
)
SI_COLUMNS = ("t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z")
SI_QUAT_COLUMNS = ("quat_w", "quat_x", "quat_y", "quat_z")

# Myo raw scales: the values in a Myo CSV are integers divided by these
MYO_QUAT_SCALE = 16384.0
MYO_ACC_SCALE = 2048.0  # per g
MYO_GYR_SCALE = 16.0  # per deg/s
MYO_GYR_RANGE = np.deg2rad(2000.0)  # rad/s
MYO_ACC_RANGE = 16.0 * GRAVITY  # m/s^2

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


# -- detection ---------------------------------------------------------------------------
def _header(path: Path) -> list[str]:
    with open(path, newline="", encoding="utf-8-sig") as f:
        for row in csv.reader(f):
            if any(cell.strip() for cell in row):
                return [cell.strip().lower() for cell in row]
    raise ImuFormatError(path, "file is empty")


def detect_format(path) -> str:
    """``"myo"``, ``"si"`` or ``"broad"`` from the file's first bytes or its CSV header."""
    path = Path(path)
    if not path.is_file():
        raise ImuFormatError(path, "no such file")
    with open(path, "rb") as f:
        head = f.read(8)
    if not head:
        raise ImuFormatError(path, "file is empty")
    if head == _HDF5_SIGNATURE:
        return "broad"
    try:
        header = _header(path)
    except UnicodeDecodeError:
        raise ImuFormatError(path, "neither HDF5 nor a text CSV file") from None
    if "timestamp" in header and any(c.startswith("gyroscope_") for c in header):
        return "myo"
    if "t" in header and any(c.startswith("gyr_") for c in header):
        return "si"
    shown = ",".join(header)[:80]
    raise ImuFormatError(
        path, f"unrecognised CSV header '{shown}': expected Myo (timestamp,gyroscope_x,...) or SI (t,gyr_x,...) columns"
    )


# -- CSV parsing -------------------------------------------------------------------------
def _read_csv(path: Path, required, optional=()) -> dict[str, np.ndarray]:
    """Columns (by lower-case name) of a CSV file as float arrays; missing values are NaN."""
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = [row for row in csv.reader(f) if any(cell.strip() for cell in row)]
    if not rows:
        raise ImuFormatError(path, "file is empty")
    header = [cell.strip().lower() for cell in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise ImuFormatError(path, f"missing column(s): {', '.join(missing)}")
    data = rows[1:]
    if not data:
        raise ImuFormatError(path, "header only, no data rows")
    wanted = list(required) + [c for c in optional if c in header]
    index = {name: header.index(name) for name in wanted}
    out = {name: np.empty(len(data)) for name in wanted}
    for r, row in enumerate(data):
        if len(row) != len(header):
            raise ImuFormatError(path, f"data row {r + 1} has {len(row)} fields, the header has {len(header)}")
        for name, c in index.items():
            cell = row[c].strip()
            if cell == "":
                out[name][r] = np.nan
                continue
            try:
                out[name][r] = float(cell)
            except ValueError:
                shown = cell if len(cell) <= 20 else cell[:17] + "..."
                raise ImuFormatError(path, f"data row {r + 1}, column {name}: '{shown}' is not a number") from None
    return out


def read_myo_csv(path, *, rate_hz=None, limits: Limits | None = None) -> Recording:
    """A Myo CSV as a ``Recording``: microseconds, deg/s and g converted to s, rad/s, m/s^2."""
    path = Path(path)
    orientation = tuple(f"orientation_{a}" for a in "wxyz")
    required = tuple(c for c in MYO_COLUMNS[1:] if c not in orientation)
    cols = _read_csv(path, required, optional=("index",) + orientation)
    t = cols["timestamp"] * 1e-6
    gyr = np.deg2rad(np.stack([cols[f"gyroscope_{a}"] for a in "xyz"], axis=1))
    acc = GRAVITY * np.stack([cols[f"acceleration_{a}"] for a in "xyz"], axis=1)
    present = [c for c in orientation if c in cols]
    if present and len(present) != 4:
        missing = [c for c in orientation if c not in cols]
        raise ImuFormatError(path, f"orientation columns incomplete, missing: {', '.join(missing)}")
    quat = np.stack([cols[c] for c in orientation], axis=1) if present else None
    if limits is None:
        limits = Limits(gyr_range=MYO_GYR_RANGE, acc_range=MYO_ACC_RANGE)
    return from_samples(t, gyr, acc, quat, source=str(path), fmt="myo", rate_hz=rate_hz, limits=limits)


def read_si_csv(path, *, rate_hz=None, limits: Limits | None = None) -> Recording:
    """An SI CSV (t s, gyroscope rad/s, accelerometer m/s^2, optional quaternion) as a ``Recording``."""
    path = Path(path)
    cols = _read_csv(path, SI_COLUMNS, optional=SI_QUAT_COLUMNS)
    gyr = np.stack([cols[f"gyr_{a}"] for a in "xyz"], axis=1)
    acc = np.stack([cols[f"acc_{a}"] for a in "xyz"], axis=1)
    present = [c for c in SI_QUAT_COLUMNS if c in cols]
    if present and len(present) != 4:
        missing = [c for c in SI_QUAT_COLUMNS if c not in cols]
        raise ImuFormatError(path, f"quaternion columns incomplete, missing: {', '.join(missing)}")
    quat = np.stack([cols[c] for c in SI_QUAT_COLUMNS], axis=1) if present else None
    return from_samples(
        cols["t"], gyr, acc, quat, source=str(path), fmt="si", rate_hz=rate_hz, limits=limits or Limits()
    )


def read_broad(path, *, rate_hz=None, limits: Limits | None = None) -> Recording:
    """A BROAD HDF5 trial as a ``Recording``; ``quat`` is the optical ground truth (ENU)."""
    path = Path(path)
    try:
        import h5py
    except ImportError:
        raise ImuFormatError(path, "reading BROAD HDF5 needs the optional package h5py (pip install h5py)") from None
    try:
        with h5py.File(path, "r") as f:
            missing = [name for name in ("imu_gyr", "imu_acc") if name not in f]
            if missing:
                raise ImuFormatError(path, f"missing dataset(s): {', '.join(missing)}")
            if "sampling_rate" not in f.attrs:
                raise ImuFormatError(path, "missing attribute sampling_rate")
            rate = float(np.asarray(f.attrs["sampling_rate"]).reshape(-1)[0])
            gyr = np.asarray(f["imu_gyr"], dtype=float)
            acc = np.asarray(f["imu_acc"], dtype=float)
            quat = np.asarray(f["opt_quat"], dtype=float) if "opt_quat" in f else None
            movement = np.asarray(f["movement"], dtype=bool).reshape(-1) if "movement" in f else None
    except ImuFormatError:
        raise
    except OSError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ImuFormatError(path, f"cannot read HDF5: {first}") from None
    if not np.isfinite(rate) or rate <= 0:
        raise ImuFormatError(path, f"sampling_rate {rate!r} is not a positive number")
    if gyr.ndim != 2 or gyr.shape[1:] != (3,):
        raise ImuFormatError(path, f"imu_gyr has shape {gyr.shape}, expected (N, 3)")
    t = np.arange(len(gyr)) / rate
    return from_samples(
        t, gyr, acc, quat, movement, source=str(path), fmt="broad", rate_hz=rate_hz, limits=limits or Limits()
    )


_READERS = {"myo": read_myo_csv, "si": read_si_csv, "broad": read_broad}


def load_recording(path, fmt: str = "auto", *, rate_hz: float | None = None, limits: Limits | None = None) -> Recording:
    """Reads an IMU file (``fmt`` one of auto, myo, si, broad) into a checked ``Recording``.

    Every problem with the file raises ``ImuFormatError`` whose ``str()`` is one line naming
    the file; defects that were bridged are listed in ``Recording.warnings``. ``rate_hz``
    forces the rate of the uniform output clock (default: the file's mean rate).
    """
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = Path(path)
    if not path.is_file():
        raise ImuFormatError(path, "no such file")
    if os.path.getsize(path) == 0:
        raise ImuFormatError(path, "file is empty")
    if fmt == "auto":
        fmt = detect_format(path)
    return _READERS[fmt](path, rate_hz=rate_hz, limits=limits)


# -- writers -----------------------------------------------------------------------------
def write_myo_csv(path, t, gyr, acc, quat=None) -> Path:
    """Writes samples as a Myo CSV: t s -> integer microseconds, rad/s -> deg/s, m/s^2 -> g.

    Values are rounded to the armband's raw resolution (1/16 deg/s, 1/2048 g, 1/16384), as a
    real recording would be; without ``quat`` the orientation columns hold the identity.
    """
    path = Path(path)
    t = np.asarray(t, dtype=float)
    n = len(t)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if quat is None else np.asarray(quat, dtype=float)
    g = np.round(np.rad2deg(np.asarray(gyr, dtype=float)) * MYO_GYR_SCALE) / MYO_GYR_SCALE
    a = np.round(np.asarray(acc, dtype=float) / GRAVITY * MYO_ACC_SCALE) / MYO_ACC_SCALE
    q = np.round(quat * MYO_QUAT_SCALE) / MYO_QUAT_SCALE
    stamps = np.round(t * 1e6).astype(np.int64)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(MYO_COLUMNS)
        for i in range(n):
            w.writerow(
                [i, stamps[i], *(f"{v:.6f}" for v in (q[i, 1], q[i, 2], q[i, 3], q[i, 0]))]
                + [f"{v:.4f}" for v in g[i]]
                + [f"{v:.6f}" for v in a[i]]
            )
    return path


def write_si_csv(path, t, gyr, acc, quat=None) -> Path:
    """Writes samples as an SI CSV (t s, gyroscope rad/s, accelerometer m/s^2, optional quaternion)."""
    path = Path(path)
    cols = [np.asarray(t, dtype=float)[:, None], np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float)]
    header = list(SI_COLUMNS)
    if quat is not None:
        cols.append(np.asarray(quat, dtype=float))
        header += list(SI_QUAT_COLUMNS)
    np.savetxt(path, np.concatenate(cols, axis=1), delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    return path
