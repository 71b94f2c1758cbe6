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
