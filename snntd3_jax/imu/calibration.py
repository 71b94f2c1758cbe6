"""Calibration from the first rest period: gyroscope bias and reference pose.

The user holds the arm still at the start of a recording. Over that rest the gyroscope
reads its own bias (the arm does not turn), and the orientation is the reference pose:
with no magnetometer, headings (and so the azimuth of targets) are measured relative to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.fusion import DEFAULT_PARAMS, FusionParams, rest_windows
from snntd3_jax.imu.recording import ImuFormatError, Recording


class CalibrationError(ImuFormatError):
    """No usable rest period; ``str()`` is one line naming the recording."""


@dataclass(frozen=True, eq=False)
class Calibration:
    """What the first rest period tells."""

    gyro_bias: np.ndarray  # (3,) rad/s, mean gyroscope over the rest
    reference_quat: np.ndarray  # (4,) w, x, y, z: the reference pose (body to earth)
    gravity: np.ndarray  # (3,) m/s^2, mean accelerometer over the rest (body frame)
    rest_start_s: float  # the rest period, s on the recording's clock
    rest_end_s: float


def first_rest(rec: Recording, min_rest_s: float = 1.0, params: FusionParams = DEFAULT_PARAMS):
    """(start, stop) sample indices of the first period of at least ``min_rest_s`` of rest.

    Rest means the RMS deviation of the gyroscope and of the accelerometer from their means
    over a ``min_rest_s`` window stay below the thresholds of ``params`` (the same test the
    filters use); the period runs from the first still window to where stillness ends.
    Raises ``CalibrationError`` if there is none.
    """
    window = max(2, round(min_rest_s * rec.rate_hz))
    test = dataclasses.replace(params, rest_window_s=window / rec.rate_hz)
    still, _ = rest_windows(rec.gyr, rec.acc, rec.rate_hz, test)
    hits = np.flatnonzero(still)
    if len(hits) == 0:
        raise CalibrationError(
            rec.source,
            f"no rest period of at least {min_rest_s:g} s (the arm must be held still at the start for calibration)",
        )
    first = hits[0]
    end = first
    while end + 1 < rec.n and still[end + 1]:
        end += 1
    return first - window + 1, end + 1


def calibrate(
    rec: Recording, quat=None, *, min_rest_s: float = 1.0, params: FusionParams = DEFAULT_PARAMS
) -> Calibration:
    """Gyroscope bias and reference pose from the first rest period of ``rec``.

    ``quat`` (N, 4), an orientation estimate of ``rec``, gives the reference pose as its mean
    over the rest. Without it the reference is the tilt of the mean accelerometer with zero
    heading, which is what ``estimate_orientation`` reports over a rest at the very start
    (its heading starts at zero); pass ``quat`` when the rest comes later.
    """
    start, stop = first_rest(rec, min_rest_s, params)
    gyro_bias = rec.gyr[start:stop].mean(axis=0)
    gravity = rec.acc[start:stop].mean(axis=0)
    if quat is not None:
        reference = Q.mean(np.asarray(quat, dtype=float)[start:stop])
    else:
        reference = Q.from_tilt(gravity)
    return Calibration(
        gyro_bias=gyro_bias,
        reference_quat=reference,
        gravity=gravity,
        rest_start_s=float(rec.t[start]),
        rest_end_s=float(rec.t[stop - 1]),
    )
