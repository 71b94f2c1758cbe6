"""From a recording to a target stream: calibrate, fuse, map, find the trials."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu.calibration import Calibration, calibrate
from snntd3_jax.imu.fusion import estimate_orientation
from snntd3_jax.imu.holds import detect_holds
from snntd3_jax.imu.mapping import DEFAULT_RADIUS, orientation_to_targets
from snntd3_jax.imu.recording import Recording


@dataclass(frozen=True, eq=False)
class ImuTargets:
    """A recording turned into targets for the arm."""

    t: np.ndarray  # (N,) s, the recording's clock
    quat: np.ndarray  # (N, 4) estimated orientation
    targets: np.ndarray  # (N, 3) m, in the trained workspace
    holds: np.ndarray  # (K, 2) s, the trials (holds after the calibration rest)
    calibration: Calibration


def imu_targets(
    rec: Recording,
    *,
    method: str = "kalman",
    radius: float = DEFAULT_RADIUS,
    min_rest_s: float = 1.0,
    include_rest: bool = False,
    **mapping,
) -> ImuTargets:
    """Calibrates on the first rest, estimates orientation, maps it to targets, finds holds.

    ``mapping`` goes to ``orientation_to_targets`` (forearm_axis, azimuth_offset, ...).
    Holds that start before the calibration rest ends (the rest itself) are dropped unless
    ``include_rest``.
    Raises ``CalibrationError`` (an ``ImuFormatError``) when there is no rest period.
    """
    bias_only = calibrate(rec, min_rest_s=min_rest_s)
    quat = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, method, gyro_bias=bias_only.gyro_bias)
    calibration = calibrate(rec, quat, min_rest_s=min_rest_s)
    targets = orientation_to_targets(quat, calibration.reference_quat, radius=radius, **mapping)
    holds = detect_holds(rec.t, rec.gyr, gyro_bias=calibration.gyro_bias)
    if not include_rest:
        holds = holds[holds[:, 0] >= calibration.rest_end_s]
    return ImuTargets(t=rec.t, quat=quat, targets=targets, holds=holds, calibration=calibration)
