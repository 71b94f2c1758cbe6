"""The file pipeline sample by sample: a uniform clock, calibration, fusion and targets as samples come.

A live stream delivers raw samples one at a time, at the device's own (jittered) times. The
pieces here turn them into what ``imu_targets`` makes of a whole recording, with the same
functions where a function exists:

- ``UniformClock`` puts the samples on a uniform clock at the stream's rate by linear
  interpolation, as ``recording.from_samples`` does for files, and bridges what a file
  reader bridges (NaN samples, gaps, repeated or out-of-order timestamps), counting each;
- ``OnlineTargets`` buffers uniform samples until the calibration window is complete (the
  same ``--calibration`` modes as files; see ``ready_to_calibrate``), calibrates on the
  buffer with ``calibrate``, runs the buffer through the filter and from then on fuses,
  maps and returns each sample's target at once. Its ``result()`` is the ``ImuTargets``
  of everything received, with the trials found as for a file.

For a stream that carries the samples of a recording, the targets equal those of
``imu_targets`` on the recording (up to the rounding of the stream's timestamps), except
for ``--calibration auto`` without a rest in the first ``AUTO_WAIT_S``: a file then uses
the stillest window of the whole recording, a stream the stillest of its first seconds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.calibration import Calibration, calibrate, parse_calibration
from snntd3_jax.imu.fusion import DEFAULT_PARAMS, FILTERS, FusionParams, RestDetector, initial_tilt
from snntd3_jax.imu.mapping import DEFAULT_RADIUS, TargetMap, orientation_to_targets
from snntd3_jax.imu.pipeline import MIN_DURATION_S, ORIENTATIONS, ImuTargets, device_offset, device_quaternions, trials
from snntd3_jax.imu.recording import ImuFormatError, Limits, Recording

_NO_QUAT = (math.nan,) * 4
AUTO_WAIT_S = 10.0  # s: --calibration auto takes the stillest window of this much stream if no rest began in it


class StreamStop(ImuFormatError):
    """A stream that cannot be followed any further; ``str()`` is one line. What came before it still counts."""


@dataclass
class StreamCounts:
    """What ``UniformClock`` bridged or dropped, for the results."""

    received: int = 0  # raw samples
    nan: int = 0  # skipped: a gyroscope or accelerometer value was not a number
    repeated: int = 0  # dropped: the same timestamp as the sample before
    out_of_order: int = 0  # dropped: a timestamp before the sample before
    gaps: int = 0  # bridged by interpolation: longer than gap_factor sample periods
    long_gaps: int = 0  # of those, longer than Limits.max_gap_s (a file with one is refused)
    longest_gap_s: float = 0.0

    def notes(self) -> list[str]:
        """One line for each kind of defect that occurred."""
        out = []
        if self.nan:
            out.append(f"skipped {self.nan} sample(s) with a value that is not a number (bridged by interpolation)")
        if self.repeated:
            out.append(f"dropped {self.repeated} sample(s) with a repeated timestamp")
        if self.out_of_order:
            out.append(f"dropped {self.out_of_order} sample(s) that came out of order (timestamp before the previous one)")
        if self.gaps:
            text = f"bridged {self.gaps} gap(s) in the stream by interpolation (longest {self.longest_gap_s:.3g} s)"
            if self.long_gaps:
                text += f"; {self.long_gaps} longer than {Limits().max_gap_s:g} s, where the orientation may have drifted"
            out.append(text)
        return out


class UniformClock:
    """Raw samples in SI units -> samples on a uniform clock at ``rate_hz`` from the first valid one.

    ``push(t, gyr, acc, quat)`` takes one raw sample (t in s on the stream's clock; quat may
    be None) and returns the uniform samples it completes, as (t, gyr, acc, quat) with t in
    s since the first sample and the values as tuples of floats: a uniform sample at time g is completed by the first raw
    sample at or after g (within a millionth of a period) and interpolated linearly from it
    and the one before, the formula of ``numpy.interp`` (quaternions by normalised lerp).
    A gap longer than ``max_bridge_s`` raises ``StreamStop``.
    """

    def __init__(self, rate_hz: float, *, limits: Limits = Limits(), max_bridge_s: float = math.inf):
        self.rate_hz, self.period = float(rate_hz), 1.0 / float(rate_hz)
        self.limits, self.max_bridge_s = limits, max_bridge_s
        self.counts = StreamCounts()
        self.t0 = None  # stream time of the first valid sample, s
        self._prev = None  # (t rel, values (6,), quat (4,) or None)
        self.n = 0  # uniform samples emitted

    def push(self, t: float, gyr, acc, quat=None) -> list:
        self.counts.received += 1
        values = (*(float(v) for v in gyr), *(float(v) for v in acc))  # plain floats: a sample costs microseconds
        if not all(math.isfinite(v) for v in values):
            self.counts.nan += 1
            return []
        if quat is not None:
            quat = tuple(float(v) for v in quat)
        if self.t0 is None:
            self.t0, self._prev, self.n = float(t), (0.0, values, quat), 1
            return [(0.0, values[:3], values[3:], _nlerp(quat, quat, 0.0))]
        rel = float(t) - self.t0
        t_prev, v_prev, q_prev = self._prev
        if rel <= t_prev:
            if rel == t_prev:
                self.counts.repeated += 1
            else:
                self.counts.out_of_order += 1
            return []
        self._check_gap(rel, rel - t_prev)
        out = []
        span = rel - t_prev
        while (g := self.n / self.rate_hz) <= rel + 1e-6 * self.period:
            if g >= rel:
                v = values
            else:  # numpy.interp's formula: slope * (x - x0) + y0
                v = tuple((b - a) / span * (g - t_prev) + a for a, b in zip(v_prev, values))
            out.append((g, v[:3], v[3:], _nlerp(q_prev, quat, (g - t_prev) / span)))
            self.n += 1
        self._prev = (rel, values, quat)
        return out

    def _check_gap(self, rel, gap):
        if gap <= self.limits.gap_factor * self.period:
            return
        if gap > self.max_bridge_s:
            raise StreamStop(
                "stream", f"timestamps jump by {gap:.3g} s at t={rel:.3f} s (more than {self.max_bridge_s:g} s): stopped"
            )
        self.counts.gaps += 1
        self.counts.long_gaps += gap > self.limits.max_gap_s
        self.counts.longest_gap_s = max(self.counts.longest_gap_s, gap)


def _nlerp(a, b, w):
    """Normalised lerp from quaternion a to b (4 floats each) by the weight w in [0, 1] (None or
    NaN at either end: b as it is)."""
    if a is None or b is None or not all(math.isfinite(v) for v in (*a, *b)):
        return b
    if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0:
        b = tuple(-v for v in b)
    w = min(max(w, 0.0), 1.0)
    q = [x + (y - x) * w for x, y in zip(a, b)]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return tuple(v / norm for v in q)


def ready_to_calibrate(mode: str, seconds, t, detector_runs, rate_hz: float) -> bool:
    """Whether the uniform samples so far (times ``t`` (N,) s) hold the calibration window of ``mode``.

    none: the first 0.1 s; start:SECONDS: a sample after SECONDS; rest: the first rest has
    ended (``detector_runs`` = (whether a still window was seen, whether stillness ended
    after it)); auto: the same, or ``AUTO_WAIT_S`` without any still window.
    """
    if len(t) == 0:
        return False
    if mode == "none":
        return len(t) >= max(1, round(0.1 * rate_hz))
    if mode == "start":
        return t[-1] >= seconds + 1e-9
    seen, ended = detector_runs
    if seen:
        return ended
    return mode == "auto" and t[-1] >= AUTO_WAIT_S


class OnlineTargets:
    """Uniform samples -> targets, as ``imu_targets`` computes them for a recording (see the module docstring).

    ``push(t, gyr, acc, quat)`` returns the (t, quat, target) rows that became known: none
    while the calibration window is incomplete, all the buffered rows when it completes,
    then one per sample. ``calibration`` is None until then.
    """

    def __init__(self, rate_hz: float, *, method: str = "kalman", calibration: str = "auto", radius: float = DEFAULT_RADIUS,
                 min_rest_s: float = 1.0, include_rest: bool = False, source: str = "stream",
                 params: FusionParams = DEFAULT_PARAMS, **mapping):  # fmt: skip
        if method not in ORIENTATIONS:
            raise ValueError(f"method must be one of {', '.join(ORIENTATIONS)}, got {method!r}")
        self.rate_hz, self.method, self.source, self.params = float(rate_hz), method, source, params
        self.mode, self.seconds = parse_calibration(calibration)
        self.min_rest_s, self.include_rest = min_rest_s, include_rest
        self.mapping = dict(radius=radius, **mapping)
        window = max(2, round(min_rest_s * rate_hz))
        self._cal_detector = RestDetector(rate_hz, dataclasses.replace(params, rest_window_s=window / rate_hz))
        self._seen_still = self._still_ended = False
        self.t, self.gyr, self.acc, self.quat_dev, self.quat, self.targets = [], [], [], [], [], []
        self.calibration: Calibration | None = None
        self._filter = self._detector = self._offset = self._map = None

    @property
    def calibrated(self) -> bool:
        return self.calibration is not None

    def push(self, t: float, gyr, acc, quat=None) -> list:
        self.t.append(float(t))
        self.gyr.append(gyr)
        self.acc.append(acc)
        self.quat_dev.append(_NO_QUAT if quat is None else quat)
        if self.calibrated:
            return [self._follow(len(self.t) - 1)]
        if self.mode in ("rest", "auto") and not self._still_ended:
            still, _ = self._cal_detector.update(gyr, acc)
            self._seen_still |= still
            self._still_ended = self._seen_still and not still
        if not ready_to_calibrate(self.mode, self.seconds, self.t, (self._seen_still, self._still_ended), self.rate_hz):
            return []
        return self._calibrate()

    def recording(self) -> Recording:
        """The uniform samples so far as a ``Recording`` (fmt "lsl")."""
        quat = np.asarray(self.quat_dev, dtype=float).reshape(-1, 4)
        quat = quat if self.method == "device" or np.isfinite(quat).any() else None
        return Recording(t=np.asarray(self.t), gyr=np.asarray(self.gyr).reshape(-1, 3), acc=np.asarray(self.acc).reshape(-1, 3),
                         rate_hz=self.rate_hz, quat=quat, source=self.source, fmt="lsl")  # fmt: skip

    def _calibrate(self) -> list:
        """Calibrates on the buffer, starts the filter on it; the rows of the whole buffer."""
        rec = self.recording()
        first = calibrate(rec, mode=self.mode, seconds=self.seconds, min_rest_s=self.min_rest_s, params=self.params)
        if self.method == "device":
            q_dev = device_quaternions(rec)
            self._offset = device_offset(rec.t, q_dev, first)
            self._last_dev = q_dev[-1]
            quat = Q.multiply(self._offset, q_dev)
        else:
            bias = None if self.mode == "none" else first.gyro_bias
            try:
                self._filter = FILTERS[self.method](initial_tilt(rec.acc, self.rate_hz), rec.acc[0], self.rate_hz, bias, self.params)
            except ImportError as err:
                raise ImuFormatError(self.source, f"{err} (or pip install -e '.[reference]')") from None
            self._detector = RestDetector(self.rate_hz, self.params)
            quat = np.array([self._fuse(k) for k in range(rec.n)])
        self.calibration = calibrate(rec, quat, mode=self.mode, seconds=self.seconds, min_rest_s=self.min_rest_s,
                                     params=self.params)  # fmt: skip
        self.quat = list(quat)
        self.targets = list(orientation_to_targets(quat, self.calibration.reference_quat, **self.mapping))
        self._map = TargetMap(self.calibration.reference_quat, **self.mapping)
        return list(zip(self.t, self.quat, self.targets))

    def _fuse(self, k: int):
        still, mean_gyr = self._detector.update(self.gyr[k], self.acc[k])
        return self._filter.update(self.gyr[k], self.acc[k], still, mean_gyr)

    def _follow(self, k: int):
        if self.method == "device":
            q = np.asarray(self.quat_dev[k], dtype=float)
            if np.all(np.isfinite(q)) and 0.5 < np.linalg.norm(q) < 2.0:  # else hold the last one
                q = q / np.linalg.norm(q)
                self._last_dev = -q if float(q @ self._last_dev) < 0.0 else q
            quat = Q.multiply(self._offset, self._last_dev)
        else:
            quat = np.asarray(self._fuse(k))
        target = self._map(quat)
        self.quat.append(quat)
        self.targets.append(target)
        return self.t[k], quat, target

    def flush(self) -> list:
        """At the end of a stream whose calibration window never completed: calibrates on what
        there is; the rows that gives (none if already calibrated or too short to calibrate)."""
        if self.calibrated or len(self.t) < 2 or self.t[-1] - self.t[0] < MIN_DURATION_S:
            return []
        return self._calibrate()

    def result(self) -> ImuTargets:
        """The ``ImuTargets`` of all samples so far (calibrating on what there is if the window is
        incomplete); ImuFormatError if they are too few to follow or calibrate on."""
        rec = self.recording()
        if rec.n < 2 or rec.duration_s < MIN_DURATION_S:
            raise ImuFormatError(
                self.source, f"stream lasted {rec.duration_s:.3g} s ({rec.n} samples); a replay needs at least {MIN_DURATION_S:g} s"
            )
        if not self.calibrated:
            self._calibrate()
        holds, notes = trials(rec, self.calibration, self.include_rest)
        return ImuTargets(t=rec.t, quat=np.asarray(self.quat), targets=np.asarray(self.targets), holds=holds,
                          calibration=self.calibration, orientation=self.method, notes=notes)  # fmt: skip
