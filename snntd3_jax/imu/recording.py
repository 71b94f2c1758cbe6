"""The IMU recording record, and the checks that turn raw samples into one.

Every reader (``io.py``) and the synthetic generator hand their raw, possibly jittered and
damaged samples to ``from_samples``, which either bridges a defect explicitly (and says so in
``Recording.warnings``) or raises ``ImuFormatError`` with a one-line message. The result is
always on a uniform clock, in SI units: seconds, rad/s, m/s^2.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as quat_ops

GRAVITY = 9.80665  # standard gravity, m/s^2: the "g" of accelerometers that report in g


class ImuFormatError(ValueError):
    """A recording that cannot be used; ``str()`` is one line: ``<file>: <problem>``."""

    def __init__(self, source, problem: str):
        self.source = str(source)
        # one line, whatever the caller passed: CLIs print str(err) and exit non-zero
        self.problem = " ".join(str(problem).split())
        super().__init__(f"{self.source}: {self.problem}")


RecordingError = ImuFormatError  # the one error type of the IMU pipeline: a file or stream a user gave that cannot be used


@dataclass(frozen=True, eq=False)
class Recording:
    """One IMU stream on a uniform clock, in SI units, body (sensor) frame."""

    t: np.ndarray  # (N,) s since the first sample of the source, uniform at rate_hz
    gyr: np.ndarray  # (N, 3) angular rate, rad/s
    acc: np.ndarray  # (N, 3) specific force, m/s^2 (reads +g upwards at rest)
    rate_hz: float  # sampling rate of t
    quat: np.ndarray | None = None  # (N, 4) w, x, y, z delivered with the data (may hold NaN)
    movement: np.ndarray | None = None  # (N,) bool, BROAD's samples to score
    warnings: tuple[str, ...] = ()  # defects that were bridged, one line each
    source: str = ""  # file path, or a description for generated data
    fmt: str = ""  # "myo", "si", "broad" or "synthetic"
    t_start_s: float = 0.0  # the source's own timestamp of t = 0, s
    layout: str = ""  # one line: the columns and units the reader used, and how it knew

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.t)

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.t[-1] - self.t[0]) if self.n else 0.0

    @property
    def dt(self) -> float:
        """Sampling period, s."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class Limits:
    """What ``from_samples`` bridges and what it refuses."""

    max_gap_s: float = 0.25  # a longer gap between timestamps is an error
    gap_factor: float = 2.5  # gaps over gap_factor x the median period are bridged and reported
    max_nan_s: float = 0.1  # a longer run without valid gyroscope/accelerometer values is an error
    max_saturated_s: float = 0.1  # a longer run at full scale is an error
    gyr_range: float | None = None  # full scale of the gyroscope, rad/s (None: detect flat tops)
    acc_range: float | None = None  # full scale of the accelerometer, m/s^2 (None: detect flat tops)
    max_gyr: float = 35.0  # rad/s (2000 deg/s); anything above means wrong units (deg/s?)


# Without a known full scale, a channel that sits at its own extreme value for 3 or more
# samples in a row is taken as clipped, if that extreme is at least as large as the smallest
# full scale that consumer IMUs offer (250 deg/s, 2 g); quantised noise alone rarely repeats
# the maximum of a whole file three times in a row.
_FLAT_TOP_RUN = 3
_FLAT_TOP_MIN = {"gyroscope": np.deg2rad(250.0) * 0.99, "accelerometer": 2.0 * GRAVITY * 0.99}


def _runs(mask):
    """(start, stop) index pairs of the runs of True in a boolean array."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _check_shapes(source, t, gyr, acc, quat, movement):
    n = len(t)
    if n == 0:
        raise ImuFormatError(source, "no data rows")
    for name, arr, width in (("gyroscope", gyr, 3), ("accelerometer", acc, 3), ("quaternion", quat, 4)):
        if arr is not None and arr.shape != (n, width):
            raise ImuFormatError(source, f"{name} has shape {arr.shape}, expected ({n}, {width})")
    if movement is not None and movement.shape != (n,):
        raise ImuFormatError(source, f"movement has shape {movement.shape}, expected ({n},)")
    if n < 2:
        raise ImuFormatError(source, "only 1 data row; need at least 2")


def _clean_timestamps(source, t, limits, notes):
    """Indices of the rows to keep; drops repeated timestamps, refuses the rest."""
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise ImuFormatError(source, f"timestamp is not a number at data row {bad[0] + 1}")
    dt = np.diff(t)
    back = np.flatnonzero(dt < 0)
    if len(back):
        i = back[0] + 1
        raise ImuFormatError(
            source, f"timestamps go backwards at data row {i + 1} (t={t[i]:.6g} s after {t[i - 1]:.6g} s)"
        )
    repeated = np.flatnonzero(dt == 0) + 1
    keep = np.setdiff1d(np.arange(len(t)), repeated)
    if len(repeated):
        notes.append(
            f"dropped {len(repeated)} row(s) with a repeated timestamp (first at data row "
            f"{repeated[0] + 1}, t={t[repeated[0]]:.6g} s)"
        )
    if len(keep) < 2:
        raise ImuFormatError(source, "fewer than 2 distinct timestamps")
    tk = t[keep]
    dt = np.diff(tk)
    worst = int(np.argmax(dt))
    if dt[worst] > limits.max_gap_s:
        raise ImuFormatError(
            source, f"gap of {dt[worst]:.3g} s in the timestamps at t={tk[worst]:.6g} s (limit {limits.max_gap_s:g} s)"
        )
    bridged = dt > limits.gap_factor * np.median(dt)
    if np.any(bridged):
        notes.append(
            f"bridged {int(bridged.sum())} gap(s) in the timestamps by interpolation (longest {dt[worst]:.3g} s "
            f"at t={tk[worst]:.6g} s)"
        )
    return keep


def _bridge_nan(source, t, values, limits, notes):
    """values (N, 6) with short NaN runs interpolated; returns (values, rows to keep)."""
    bad = ~np.all(np.isfinite(values), axis=1)
    keep = np.ones(len(t), dtype=bool)
    if not np.any(bad):
        return values, keep
    if np.all(bad):
        raise ImuFormatError(source, "no row has valid gyroscope and accelerometer values")
    n_interior, n_rows, longest = 0, 0, 0.0
    for start, stop in _runs(bad):
        # how long the signal is unknown: from the last good sample to the next good one
        t0 = t[start - 1] if start > 0 else t[start]
        t1 = t[stop] if stop < len(t) else t[stop - 1]
        if t1 - t0 > limits.max_nan_s:
            raise ImuFormatError(
                source,
                f"no valid gyroscope/accelerometer values for {t1 - t0:.3g} s ({stop - start} rows) "
                f"from t={t[start]:.6g} s (limit {limits.max_nan_s:g} s)",
            )
        if start == 0 or stop == len(t):
            keep[start:stop] = False  # nothing to interpolate from on one side: trim
            notes.append(
                f"trimmed {stop - start} row(s) without valid values at the {'start' if start == 0 else 'end'}"
            )
        else:
            n_interior += 1
            n_rows += stop - start
            longest = max(longest, t1 - t0)
    values = values.copy()
    for c in range(values.shape[1]):
        ok = np.isfinite(values[:, c])
        values[~ok, c] = np.interp(t[~ok], t[ok], values[ok, c])
    if n_interior:
        notes.append(f"interpolated {n_interior} run(s) of missing values ({n_rows} rows, longest gap {longest:.3g} s)")
    return values, keep


def _check_units(source, gyr, acc, limits):
    norm = np.median(np.linalg.norm(acc, axis=1))
    if not 0.5 * GRAVITY < norm < 2.0 * GRAVITY:
        raise ImuFormatError(
            source,
            f"median accelerometer magnitude is {norm:.3g} m/s^2, not near 9.81: wrong units (g instead of m/s^2? see --imu-acc-unit)",
        )
    peak = float(np.max(np.abs(gyr)))
    if peak > limits.max_gyr:
        raise ImuFormatError(
            source,
            f"gyroscope reaches {peak:.4g} rad/s, above {limits.max_gyr:g}: wrong units (deg/s instead of rad/s? see --imu-gyro-unit)",
        )


def _check_saturation(source, t, gyr, acc, limits, notes):
    for name, values, full_scale in (("gyroscope", gyr, limits.gyr_range), ("accelerometer", acc, limits.acc_range)):
        mag = np.abs(values)
        if full_scale is not None:
            at_limit = np.any(mag >= 0.999 * full_scale, axis=1)
            scale_text = f"full scale {full_scale:.4g}"
        else:
            at_limit = np.zeros(len(t), dtype=bool)
            for c in range(values.shape[1]):
                top = mag[:, c].max()
                if top < _FLAT_TOP_MIN[name]:
                    continue
                for start, stop in _runs(mag[:, c] == top):
                    if stop - start >= _FLAT_TOP_RUN:
                        at_limit[start:stop] = True
            scale_text = "flat at its extreme value"
        if not np.any(at_limit):
            continue
        runs = _runs(at_limit)
        start, stop = max(runs, key=lambda r: t[r[1] - 1] - t[r[0]])
        span = t[min(stop, len(t) - 1)] - t[start]
        unit = "rad/s" if name == "gyroscope" else "m/s^2"
        if span > limits.max_saturated_s:
            raise ImuFormatError(
                source, f"{name} saturated ({scale_text} {unit}) for {span:.3g} s from t={t[start]:.6g} s"
            )
        notes.append(
            f"{int(at_limit.sum())} {name} sample(s) saturated ({scale_text} {unit}), longest {span:.3g} s at "
            f"t={t[start]:.6g} s: orientation may be off there"
        )


def _uniform_rate(t) -> tuple[float, bool]:
    """(rate in Hz, whether t is already uniform). Rates within 1 % of an integer snap to it."""
    dt = np.diff(t)
    rate = (len(t) - 1) / (t[-1] - t[0])
    uniform = bool(np.max(np.abs(dt - dt.mean())) < 1e-6 * dt.mean() + 1e-12)
    if not uniform and abs(rate - round(rate)) < 0.01 * rate:
        rate = float(round(rate))
    return float(rate), uniform


def from_samples(
    t,
    gyr,
    acc,
    quat=None,
    movement=None,
    *,
    source: str,
    fmt: str,
    rate_hz: float | None = None,
    limits: Limits = Limits(),
    notes=(),
    layout: str = "",
) -> Recording:
    """A ``Recording`` from raw samples in SI units, checked, bridged and on a uniform clock.

    t (N,) in s, any origin, possibly jittered; gyr (N, 3) rad/s; acc (N, 3) m/s^2; quat
    (N, 4) w, x, y, z or None; movement (N,) bool or None. Repeated timestamps are dropped,
    short gaps and short NaN runs are interpolated and leading or trailing NaN rows trimmed
    (each reported in ``warnings``); backwards timestamps, long gaps, long NaN runs, long
    saturation, implausible units and implausible sampling rates (outside 1 Hz to 10 kHz)
    raise ``ImuFormatError``. The uniform clock runs at
    ``rate_hz`` or, by default, at the mean rate of the timestamps (snapped to a whole
    number of Hz when within 1 %); gyroscope and accelerometer are interpolated linearly
    onto it, quaternions by normalised lerp.
    """
    notes = list(notes)
    t = np.asarray(t, dtype=float).reshape(-1)
    gyr = np.asarray(gyr, dtype=float)
    acc = np.asarray(acc, dtype=float)
    quat = None if quat is None else np.asarray(quat, dtype=float)
    movement = None if movement is None else np.asarray(movement, dtype=bool)
    _check_shapes(source, t, gyr, acc, quat, movement)

    keep = _clean_timestamps(source, t, limits, notes)
    t, gyr, acc = t[keep], gyr[keep], acc[keep]
    quat = None if quat is None else quat[keep]
    movement = None if movement is None else movement[keep]

    values, rows = _bridge_nan(source, t, np.concatenate([gyr, acc], axis=1), limits, notes)
    t, gyr, acc = t[rows], values[rows, :3], values[rows, 3:]
    quat = None if quat is None else quat[rows]
    movement = None if movement is None else movement[rows]
    if len(t) < 2:
        raise ImuFormatError(source, "fewer than 2 valid rows")
    if quat is not None and fmt != "broad" and not np.all(np.isfinite(quat)):
        # the device quaternion is informative only: keep NaN rows, but say so
        notes.append(f"{int((~np.all(np.isfinite(quat), axis=1)).sum())} quaternion row(s) missing (kept as NaN)")

    _check_units(source, gyr, acc, limits)
    _check_saturation(source, t, gyr, acc, limits, notes)

    auto_rate, uniform = _uniform_rate(t)
    if not 1.0 <= auto_rate <= 10_000.0:
        raise ImuFormatError(
            source, f"sampling rate of {auto_rate:.4g} Hz is implausible: timestamps in the wrong unit? (see --imu-time-unit)"
        )
    t0 = float(t[0])
    if rate_hz is None and uniform:
        rate_hz, t_new = auto_rate, t - t0
    else:
        rate_hz = float(rate_hz if rate_hz is not None else auto_rate)
        t_new, gyr, acc, quat, movement = _resample(t - t0, gyr, acc, quat, movement, rate_hz)
    return Recording(t=t_new, gyr=gyr, acc=acc, rate_hz=rate_hz, quat=quat, movement=movement, warnings=tuple(notes),
                     source=str(source), fmt=fmt, t_start_s=t0, layout=layout)  # fmt: skip


def _resample(rel, gyr, acc, quat, movement, rate_hz: float):
    """(t, gyr, acc, quat, movement) on a uniform clock at ``rate_hz`` from 0, from samples at times
    ``rel`` (s from the first): linear for gyroscope and accelerometer, normalised lerp for
    quaternions, the nearest sample for the movement flags."""
    m = int(np.floor(rel[-1] * rate_hz + 1e-9)) + 1
    t_new = np.arange(m) / rate_hz
    gyr = np.stack([np.interp(t_new, rel, gyr[:, i]) for i in range(3)], axis=1)
    acc = np.stack([np.interp(t_new, rel, acc[:, i]) for i in range(3)], axis=1)
    if quat is not None:
        with np.errstate(invalid="ignore", divide="ignore"):  # zero or NaN rows stay NaN (reported by the caller)
            quat = quat_ops.interpolate(rel, quat, t_new)
    if movement is not None:
        nearest = np.clip(np.searchsorted(rel, t_new - 0.5 / rate_hz), 0, len(rel) - 1)
        movement = movement[nearest]
    return t_new, gyr, acc, quat, movement


def _cumulative_integral(t, x):
    """Integral (N, C) of the piecewise-linear x (N, C) from t[0] to each t, trapezoid rule."""
    steps = 0.5 * (x[1:] + x[:-1]) * np.diff(t)[:, None]
    return np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(steps, axis=0)])


def resample(rec: Recording, rate_hz: float, antialias: bool = True) -> Recording:
    """``rec`` on a new uniform clock at ``rate_hz``.

    With ``antialias`` (for decimation), each new sample is the mean of the signal over the
    sample period that ends at it, as a sensor with an averaging filter reports; the rate
    integrated over one period then is exactly the rotation of that period. Without it,
    the signals are interpolated linearly at the new times (no low-pass: aliasing stays).
    Quaternions are interpolated at the new times, the movement mask taken from the nearest
    sample.
    """
    period = 1.0 / rate_hz
    if antialias:
        first = rec.t[0] + period  # the first full period
    else:
        first = rec.t[0]
    m = int(np.floor((rec.t[-1] - first) * rate_hz + 1e-9)) + 1
    if m < 2:
        raise ImuFormatError(rec.source, f"too short to resample to {rate_hz:g} Hz")
    t_new = first + np.arange(m) * period
    signals = np.concatenate([rec.gyr, rec.acc], axis=1)
    if antialias:
        integral = _cumulative_integral(rec.t, signals)
        at = lambda times: np.stack([np.interp(times, rec.t, integral[:, i]) for i in range(6)], axis=1)
        out = (at(t_new) - at(t_new - period)) / period
    else:
        out = np.stack([np.interp(t_new, rec.t, signals[:, i]) for i in range(6)], axis=1)
    quat = None if rec.quat is None else quat_ops.interpolate(rec.t, rec.quat, t_new)
    movement = None
    if rec.movement is not None:
        nearest = np.clip(np.round((t_new - rec.t[0]) * rec.rate_hz).astype(int), 0, rec.n - 1)
        movement = rec.movement[nearest]
    return dataclasses.replace(
        rec, t=t_new, gyr=out[:, :3], acc=out[:, 3:], rate_hz=float(rate_hz), quat=quat, movement=movement
    )
