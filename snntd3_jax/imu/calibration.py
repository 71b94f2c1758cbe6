"""Calibration: the gyroscope bias and the reference pose, from a still window of the recording.

Over a still window the gyroscope reads its own bias (the arm does not turn), and the mean
orientation there is the reference pose: with no magnetometer, headings (and so the azimuth
of targets) are measured relative to it. Where the window comes from (``mode``):

- ``"rest"``: the first rest period of at least ``min_rest_s`` (the strict protocol: the arm
  held still at the start); none is an error;
- ``"auto"`` (what the CLI uses): that rest if there is one, else the stillest window of
  ``STILLEST_WINDOW_S`` (or the whole recording if shorter), whose mean gyroscope is taken as
  the bias only if it is below ``FusionParams.rest_max_rate`` (a faster mean is a slow turn,
  not a bias, and is left to the filter);
- ``"start:SECONDS"``: the first SECONDS, taken as still whatever the data say;
- ``"none"``: the first sample is the reference pose and the bias is zero.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.fusion import DEFAULT_PARAMS, FusionParams, rest_windows
from snntd3_jax.imu.recording import ImuFormatError, Recording

MODES = ("auto", "rest", "start", "none")
STILLEST_WINDOW_S = 0.5  # s, the window the auto mode looks for when there is no rest


class CalibrationError(ImuFormatError):
    """No usable calibration window; ``str()`` is one line naming the recording."""


def parse_calibration(text: str) -> tuple[str, float | None]:
    """``"auto"``, ``"rest"``, ``"none"`` or ``"start:SECONDS"`` -> (mode, seconds); ValueError if malformed."""
    text = str(text).strip().lower()
    if text in ("auto", "rest", "none"):
        return text, None
    if text.startswith("start:"):
        try:
            seconds = float(text[len("start:") :])
        except ValueError:
            seconds = math.nan
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValueError(f"start:SECONDS needs a positive number of seconds, got {text!r}")
        return "start", seconds
    raise ValueError(f"calibration must be auto, rest, start:SECONDS or none, got {text!r}")


@dataclass(frozen=True, eq=False)
class Calibration:
    """What the calibration window tells."""

    gyro_bias: np.ndarray  # (3,) rad/s, mean gyroscope over the window (zeros for mode none)
    reference_quat: np.ndarray  # (4,) w, x, y, z: the reference pose (body to earth)
    gravity: np.ndarray  # (3,) m/s^2, mean accelerometer over the window (body frame)
    rest_start_s: float  # the window, s on the recording's clock
    rest_end_s: float
    mode: str = "rest"  # auto, rest, start or none
    gyro_rms_deg_s: float = math.nan  # RMS deviation of the gyroscope from its mean over the window
    description: str = ""  # one line, e.g. "calibration: first rest 0.00-4.98 s (gyro 0.10 deg/s rms)"

    def summary(self) -> dict:
        """JSON-ready: mode, window_s, gyro_rms_deg_s, gyro_bias_deg_s, description."""
        window = None if self.mode == "none" else [round(self.rest_start_s, 4), round(self.rest_end_s, 4)]
        return {
            "mode": self.mode,
            "window_s": window,
            "gyro_rms_deg_s": None if math.isnan(self.gyro_rms_deg_s) else round(self.gyro_rms_deg_s, 4),
            "gyro_bias_deg_s": [round(float(v), 4) for v in np.rad2deg(self.gyro_bias)],
            "description": self.description,
        }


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
            f"no rest period of at least {min_rest_s:g} s (the arm must be held still at the start for "
            "calibration; --calibration auto uses the stillest window instead)",
        )
    first = hits[0]
    end = first
    while end + 1 < rec.n and still[end + 1]:
        end += 1
    return first - window + 1, end + 1


def _window_deviation(x, w):
    """RMS deviation (N - w + 1,) of x (N, 3) from its mean over each window of w samples."""
    c1 = np.cumsum(np.concatenate([np.zeros((1, 3)), x]), axis=0)
    c2 = np.cumsum(np.concatenate([[0.0], np.sum(x * x, axis=1)]))
    m = (c1[w:] - c1[:-w]) / w
    return np.sqrt(np.maximum((c2[w:] - c2[:-w]) / w - np.sum(m * m, axis=1), 0.0))


def stillest_window(rec: Recording, window_s: float = STILLEST_WINDOW_S, params: FusionParams = DEFAULT_PARAMS):
    """(start, stop) sample indices of the window of ``window_s`` (or all of ``rec`` if shorter)
    where the gyroscope and accelerometer vary least, each measured against its rest threshold."""
    w = int(min(max(2, round(window_s * rec.rate_hz)), rec.n))
    score = _window_deviation(rec.gyr, w) / params.rest_gyr_dev + _window_deviation(rec.acc, w) / params.rest_acc_dev
    start = int(np.argmin(score))
    return start, start + w


def _gyro_rms_deg_s(gyr) -> float:
    return float(np.rad2deg(np.sqrt(np.mean(np.sum((gyr - gyr.mean(axis=0)) ** 2, axis=1))))) if len(gyr) else math.nan


def calibrate(
    rec: Recording,
    quat=None,
    *,
    mode: str = "rest",
    seconds: float | None = None,
    min_rest_s: float = 1.0,
    params: FusionParams = DEFAULT_PARAMS,
) -> Calibration:
    """Gyroscope bias and reference pose of ``rec`` by ``mode`` (see the module docstring).

    ``quat`` (N, 4), an orientation estimate of ``rec``, gives the reference pose as its mean
    over the window (its first row for mode none). Without it the reference is the tilt of
    the mean accelerometer with zero heading, which is what ``estimate_orientation`` reports
    over a still window at the very start (its heading starts at zero). ``seconds`` is the
    length of the start window of mode ``"start"``.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    span = lambda a, b: f"{rec.t[a]:.2f}-{rec.t[b - 1]:.2f} s"  # noqa: E731
    if mode == "none":
        m = max(1, min(rec.n, round(0.1 * rec.rate_hz)))
        gravity = rec.acc[:m].mean(axis=0)
        reference = Q.normalize(np.asarray(quat, dtype=float)[0]) if quat is not None else Q.from_tilt(gravity)
        return Calibration(
            gyro_bias=np.zeros(3), reference_quat=reference, gravity=gravity,
            rest_start_s=float(rec.t[0]), rest_end_s=float(rec.t[0]), mode="none",
            description="calibration: none (the first sample is the reference pose, no gyroscope bias)",
        )  # fmt: skip
    bias_ok = True
    if mode == "start":
        if seconds is None or not seconds > 0:
            raise ValueError("mode 'start' needs seconds > 0")
        if seconds > rec.duration_s + 0.5 * rec.dt:
            raise CalibrationError(
                rec.source, f"calibration start:{seconds:g} needs {seconds:g} s but the recording lasts {rec.duration_s:.3g} s"
            )
        start, stop = 0, max(2, min(rec.n, int(np.searchsorted(rec.t, rec.t[0] + seconds + 1e-9))))
        what = f"first {seconds:g} s, {span(start, stop)}"
    else:
        try:
            start, stop = first_rest(rec, min_rest_s, params)
            what = f"first rest {span(start, stop)}"
            if mode == "auto":
                mode = "auto:rest"
        except CalibrationError:
            if mode == "rest":
                raise
            start, stop = stillest_window(rec, params=params)
            mean = rec.gyr[start:stop].mean(axis=0)
            bias_ok = bool(np.linalg.norm(mean) < params.rest_max_rate)
            what = f"stillest window {span(start, stop)}"
            mode = "auto:stillest"
    gyr = rec.gyr[start:stop]
    rms = _gyro_rms_deg_s(gyr)
    gyro_bias = gyr.mean(axis=0) if bias_ok else np.zeros(3)
    gravity = rec.acc[start:stop].mean(axis=0)
    if quat is not None:
        reference = Q.mean(np.asarray(quat, dtype=float)[start:stop])
    else:
        reference = Q.from_tilt(gravity)
    line = f"calibration: {what} (gyro {rms:.2g} deg/s rms)"
    if mode == "auto:stillest":
        line += f", no rest of {min_rest_s:g} s found"
        if not bias_ok:
            line += f"; its mean rate {np.rad2deg(np.linalg.norm(gyr.mean(axis=0))):.2g} deg/s is a turn, not a bias: bias left to the filter"
    return Calibration(
        gyro_bias=gyro_bias,
        reference_quat=reference,
        gravity=gravity,
        rest_start_s=float(rec.t[start]),
        rest_end_s=float(rec.t[stop - 1]),
        mode=mode,
        gyro_rms_deg_s=rms,
        description=line,
    )
