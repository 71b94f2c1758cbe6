"""Holds in an IMU stream: periods where the arm keeps its pose, the trials of a replay."""

from __future__ import annotations

import math

import numpy as np


def detect_holds(
    t,
    gyr,
    *,
    gyro_bias=None,
    max_rate: float = math.radians(5.0),
    min_duration_s: float = 0.5,
    smooth_s: float = 0.2,
):
    """Holds (K, 2): [start, end] times in s where the arm turns slower than ``max_rate``.

    t (N,) s, uniform; gyr (N, 3) rad/s; ``gyro_bias`` (3,) rad/s is subtracted first. The
    angular velocity is smoothed by a centred moving average over ``smooth_s`` (offline: holds
    define the trials after the fact), and every run below ``max_rate`` rad/s lasting at
    least ``min_duration_s`` is a hold. A human hold sways by a fraction of a degree, well
    under the 5 deg/s default; a reach peaks at tens of deg/s.
    """
    t = np.asarray(t, dtype=float)
    gyr = np.asarray(gyr, dtype=float)
    if len(t) < 2:
        return np.zeros((0, 2))
    if gyro_bias is not None:
        gyr = gyr - np.asarray(gyro_bias, dtype=float)
    dt = float(np.median(np.diff(t)))
    width = max(1, round(smooth_s / dt))
    if width > 1:
        # the rate vector is averaged before its norm is taken: white noise (several deg/s
        # per axis on a Myo) then averages out instead of adding up in the norm; edge-padded
        # so the ends are not pulled towards zero
        kernel = np.ones(width) / width
        padded = np.pad(gyr, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
        gyr = np.stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(3)], axis=1)
    speed = np.linalg.norm(gyr, axis=1)
    slow = speed < max_rate
    edges = np.diff(np.concatenate([[0], slow.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    holds = [(t[a], t[b - 1]) for a, b in zip(starts, stops) if t[b - 1] - t[a] >= min_duration_s]
    return np.asarray(holds, dtype=float).reshape(-1, 2)


class HoldCounter:
    """``detect_holds`` as samples come, for a running count: ``update(t, gyr)`` returns the holds
    completed so far (a hold completes when the arm starts to move again).

    The centred moving average of ``detect_holds`` needs half its window of later samples,
    so a sample's speed is known ``smooth_s / 2`` after it; the count lags by that much. At
    the start the window is shorter instead of edge-padded, so the first holds' edges can
    differ from the offline detection by a sample or two.
    """

    def __init__(self, rate_hz: float, *, gyro_bias=None, max_rate: float = math.radians(5.0), min_duration_s: float = 0.5,
                 smooth_s: float = 0.2, after_s: float = -math.inf):  # fmt: skip
        self.width = max(1, round(smooth_s * rate_hz))
        self.bias = np.zeros(3) if gyro_bias is None else np.asarray(gyro_bias, dtype=float)
        self.max_rate, self.min_duration_s, self.after_s = max_rate, min_duration_s, after_s
        self._window: list = []  # (t, rate) of the last `width` samples
        self._run_start = None  # time the current slow run began
        self.holds = 0

    def update(self, t: float, gyr) -> int:
        self._window.append((float(t), np.asarray(gyr, dtype=float) - self.bias))
        if len(self._window) > self.width:
            self._window.pop(0)
        centre_t = self._window[len(self._window) // 2][0] if len(self._window) == self.width else None
        if centre_t is None:
            return self.holds
        slow = float(np.linalg.norm(np.mean([g for _, g in self._window], axis=0))) < self.max_rate
        if slow and self._run_start is None:
            self._run_start = centre_t
        elif not slow and self._run_start is not None:
            if centre_t - self._run_start >= self.min_duration_s and self._run_start >= self.after_s:
                self.holds += 1
            self._run_start = None
        return self.holds
