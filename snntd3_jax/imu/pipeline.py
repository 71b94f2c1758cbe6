"""From a recording to a target stream: calibrate, fuse (or take the device's quaternion), map, find the trials."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.calibration import Calibration, calibrate, parse_calibration
from snntd3_jax.imu.fusion import METHODS, estimate_orientation
from snntd3_jax.imu.holds import detect_holds
from snntd3_jax.imu.mapping import DEFAULT_RADIUS, orientation_to_targets
from snntd3_jax.imu.recording import ImuFormatError, Recording

ORIENTATIONS = METHODS + ("device",)
MIN_DURATION_S = 0.25  # s: shorter recordings hold too few control steps to score a trial
SHORT_HOLD_S = 0.2  # s: the shortest hold taken when no hold of the default length is found


@dataclass(frozen=True, eq=False)
class ImuTargets:
    """A recording turned into targets for the arm."""

    t: np.ndarray  # (N,) s, the recording's clock
    quat: np.ndarray  # (N, 4) orientation, body to a z-up earth frame
    targets: np.ndarray  # (N, 3) m, in the trained workspace
    holds: np.ndarray  # (K, 2) s, the trials (holds after the calibration window)
    calibration: Calibration
    orientation: str = "kalman"  # kalman, complementary, vqf or device
    notes: tuple[str, ...] = ()  # how trials were bridged, one line each


def device_orientation(rec: Recording, calibration: Calibration) -> np.ndarray:
    """The recording's own quaternion (N, 4) as body-to-earth orientations, relative to the calibration.

    The device's world frame is its own (the Myo's is not tied to gravity), so only its
    rotation relative to the calibration window is used: ``q(t) = q_ref * conj(q_dev_ref) *
    q_dev(t)``, with ``q_ref`` the tilt of the window's mean accelerometer (heading zero) and
    ``q_dev_ref`` the device quaternion's mean over the window. Missing rows are interpolated.
    """
    q = device_quaternions(rec)
    return Q.multiply(device_offset(rec.t, q, calibration), q)


def device_quaternions(rec: Recording) -> np.ndarray:
    """The device quaternion (N, 4) normalised, sign-continuous, missing rows interpolated;
    ImuFormatError if there is none or hardly any row is a unit quaternion."""
    if rec.quat is None:
        raise ImuFormatError(
            rec.source,
            "has no orientation quaternion: --orientation device needs quaternion columns "
            "(orientation_w/x/y/z, quat_w/..., or a Myo Data Capture orientation-*.csv)",
        )
    q = np.asarray(rec.quat, dtype=float)
    norm = np.linalg.norm(q, axis=1)
    ok = np.isfinite(norm) & (norm > 0.5) & (norm < 2.0)
    if ok.sum() < 2:
        raise ImuFormatError(rec.source, "the device quaternion is missing or not a unit quaternion in nearly every row")
    q = Q.make_continuous(Q.normalize(q[ok]))
    return Q.interpolate(rec.t[ok], q, rec.t) if not ok.all() else q


def device_offset(t, q_dev, calibration: Calibration) -> np.ndarray:
    """``q_ref * conj(q_dev_ref)`` (4,): what turns device quaternions (N, 4) at times t (N,)
    s into body-to-earth orientations relative to the calibration window."""
    window = (t >= calibration.rest_start_s - 1e-9) & (t <= calibration.rest_end_s + 1e-9)
    q_dev_ref = Q.mean(q_dev[window]) if window.any() else q_dev[0]
    return Q.multiply(Q.from_tilt(calibration.gravity), Q.conjugate(q_dev_ref))


def trials(rec: Recording, calibration: Calibration, include_rest: bool = False):
    """(holds (K, 2) s, notes): holds after the calibration window, bridged when there are none."""
    bias = calibration.gyro_bias
    holds = detect_holds(rec.t, rec.gyr, gyro_bias=bias)
    start = -np.inf if include_rest or calibration.mode == "none" else calibration.rest_end_s
    after = holds[holds[:, 0] >= start]
    if len(after):
        return after, ()
    short = detect_holds(rec.t, rec.gyr, gyro_bias=bias, min_duration_s=SHORT_HOLD_S)
    short = short[short[:, 0] >= start]
    if len(short):
        return short, (f"no hold of 0.5 s after the calibration window: {len(short)} shorter hold(s) of at least {SHORT_HOLD_S:g} s are the trials",)
    if len(holds):
        return holds, ("no hold after the calibration window: the hold(s) overlapping it are the trials",)
    whole = np.array([[rec.t[0], rec.t[-1]]])
    return whole, (f"no hold found: the whole recording ({rec.t[0]:.2f}-{rec.t[-1]:.2f} s) is one trial",)


def imu_targets(
    rec: Recording,
    *,
    method: str = "kalman",
    radius: float = DEFAULT_RADIUS,
    min_rest_s: float = 1.0,
    include_rest: bool = False,
    calibration: str = "auto",
    **mapping,
) -> ImuTargets:
    """Calibrates, estimates orientation, maps it to targets, finds the holds (the trials).

    ``calibration``: auto, rest, start:SECONDS or none (see ``calibration.py``). ``method``:
    kalman, complementary, vqf (fusion of gyroscope and accelerometer) or device (the
    recording's own quaternion, relative to the calibration window). ``mapping`` goes to
    ``orientation_to_targets`` (forearm_axis, azimuth_offset, ...). Holds that start before
    the calibration window ends are dropped unless ``include_rest``; when no hold is left the
    trials are bridged (shorter holds, the holds inside the window, or the whole recording)
    and ``notes`` says how. Raises ``ImuFormatError`` (``CalibrationError`` for mode rest
    without a rest) for a recording that cannot be used.
    """
    if method not in ORIENTATIONS:
        raise ValueError(f"method must be one of {', '.join(ORIENTATIONS)}, got {method!r}")
    mode, seconds = parse_calibration(calibration)
    if rec.duration_s < MIN_DURATION_S:
        raise ImuFormatError(
            rec.source, f"recording lasts {rec.duration_s:.3g} s ({rec.n} samples); a replay needs at least {MIN_DURATION_S:g} s"
        )
    first = calibrate(rec, mode=mode, seconds=seconds, min_rest_s=min_rest_s)
    if method == "device":
        quat = device_orientation(rec, first)
    else:
        bias = None if mode == "none" else first.gyro_bias
        try:
            quat = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, method, gyro_bias=bias)
        except ImportError as err:
            raise ImuFormatError(rec.source, f"{err} (or pip install -e '.[reference]')") from None
    cal = calibrate(rec, quat, mode=mode, seconds=seconds, min_rest_s=min_rest_s)
    targets = orientation_to_targets(quat, cal.reference_quat, radius=radius, **mapping)
    holds, notes = trials(rec, cal, include_rest)
    return ImuTargets(t=rec.t, quat=quat, targets=targets, holds=holds, calibration=cal, orientation=method, notes=notes)
