"""Orientation from gyroscope and accelerometer: complementary and Kalman fusion on quaternions.

As in Park et al. (2025), gyroscope integration (accurate over seconds, drifting over minutes)
is combined with the accelerometer's tilt (noisy and disturbed by motion, but drift-free),
and a Kalman filter weighs the two against their noise. Everything runs on quaternions:
filters on Euler angles break down under 3-D rotation (gimbal lock at +-90 degrees pitch
and angle wrap-around), so Euler angles are an output format only (``quaternion.to_euler``).

Both filters share three ideas:

1. Strapdown integration: the bias-corrected gyroscope turns a "strapdown" frame
   ``q_gyr``, ``q_gyr <- q_gyr * exp((gyr - bias) dt)``; it is an almost inertial frame.
2. The accelerometer is rotated into that frame and low-passed there (2nd-order
   Butterworth, time constant ``tau_acc_s``). In that frame gravity stands still while the
   sensor rotates, so the low-pass removes linear acceleration and vibration without lagging
   behind rotations. This is the central idea of VQF (D. Laidig and T. Seel, "VQF: Highly
   accurate IMU orientation estimation with bias estimation and magnetic disturbance
   rejection", Information Fusion 91, 2023), written here from the paper's description.
3. An earth-frame inclination correction ``q_inc`` (a rotation about horizontal axes) turns
   the strapdown frame so that the low-passed gravity points up; the output is
   ``q = q_inc * q_gyr``. Heading is unobservable without a magnetometer and is left to the
   gyroscope: it starts at zero (``quaternion.from_tilt`` of the first samples) and drifts
   only with the residual gyroscope bias.

``complementary`` applies the whole inclination correction at each sample (the low-pass is
the complementary split: low frequencies of the tilt from the accelerometer, high ones from
the gyroscope) and averages the gyroscope during detected rest to estimate its bias.

``kalman`` is an error-state Kalman filter with state ``[c_x, c_y, db_x, db_y, db_z]``: the
small inclination error of the estimate (rad, earth frame) and the error of the gyroscope
bias estimate (rad/s, body frame). The inclination error grows with gyroscope noise and
with ``-R db dt``; it is measured by the horizontal part of the low-passed gravity direction
at every sample, and the bias error is measured directly by the mean gyroscope rate during
detected rest. After each update the error is moved into ``q_inc`` and the bias estimate
(the usual multiplicative reset). The bias thus is estimated at rest and, through the
correlation the motion creates between tilt and bias, also while moving.

``vqf`` calls the reference implementation (``pip install vqf``) for comparison.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from snntd3_jax.imu import quaternion as Q

METHODS = ("kalman", "complementary", "vqf")


@dataclass(frozen=True)
class FusionParams:
    """Tuning of the filters; the defaults were tuned on five BROAD trials at 50 Hz."""

    tau_acc_s: float = 3.0  # low-pass time constant of the accelerometer in the strapdown frame, s
    gyr_noise: float = 0.003  # Kalman: gyroscope white noise + unmodelled rate error, rad/s
    acc_noise: float = 0.01  # Kalman: noise of the low-passed gravity direction, rad
    bias_walk: float = 1e-5  # Kalman: random walk of the gyroscope bias, rad/s/sqrt(s)
    # Kalman: prior std of the bias when none is given, rad/s. Kept modest on purpose: the
    # gravity measurement is low-passed, so it shows a bias-induced drift only with a lag of
    # about tau_acc_s, and a filter free to move the bias fast would chase that lag (a
    # tumbling test body drifted by 1.7 degrees with 0.1 rad/s, 0.14 with 0.01). The rest
    # measurement still pulls a larger bias in within seconds.
    bias_prior: float = 0.01
    bias_prior_given: float = 0.005  # Kalman: prior std of a given bias (calibration), rad/s
    rest_bias_noise: float = 0.003  # Kalman: noise of the rest measurement of the bias, rad/s
    rest_bias_tau_s: float = 1.0  # complementary: time constant of the bias average at rest, s
    rest_window_s: float = 1.5  # rest: the sensor must be still over this window, s
    rest_gyr_dev: float = math.radians(0.6)  # rest: RMS deviation of the gyroscope in the window, rad/s
    rest_acc_dev: float = 0.2  # rest: RMS deviation of the accelerometer in the window, m/s^2
    rest_max_rate: float = math.radians(3.0)  # rest: |mean rate - bias| must stay below this, rad/s


DEFAULT_PARAMS = FusionParams()


def _butterworth2(tau_s: float, dt: float):
    """Coefficients (b0, b1, b2, a1, a2) of a 2nd-order Butterworth low-pass, bilinear transform.

    The cut-off sqrt(2) / (2 pi tau) gives the filter the time constant tau of a first-order
    low-pass (as in VQF), with a steeper roll-off against vibration.
    """
    fc = math.sqrt(2.0) / (2.0 * math.pi * tau_s)
    c = math.tan(math.pi * fc * dt)
    d = c * c + math.sqrt(2.0) * c + 1.0
    b0 = c * c / d
    return b0, 2.0 * b0, b0, 2.0 * (c * c - 1.0) / d, (1.0 - math.sqrt(2.0) * c + c * c) / d


def rest_windows(gyr, acc, rate_hz: float, params: FusionParams = DEFAULT_PARAMS):
    """(still, mean_gyr): causal rest detection over a sliding window.

    ``still[k]`` (N,) is True when, over the ``rest_window_s`` ending at sample k, the RMS
    deviation of the gyroscope from its window mean is below ``rest_gyr_dev`` and that of
    the accelerometer below ``rest_acc_dev``; ``mean_gyr[k]`` (N, 3) is the window mean of
    the gyroscope in rad/s, which at rest is the bias. Vectorised with cumulative sums.
    """
    gyr, acc = np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float)
    n = len(gyr)
    w = max(2, round(params.rest_window_s * rate_hz))
    still = np.zeros(n, dtype=bool)
    mean_gyr = np.zeros((n, 3))
    if n < w:
        return still, mean_gyr

    def window_stats(x):
        c1 = np.cumsum(np.concatenate([np.zeros((1, 3)), x]), axis=0)
        c2 = np.cumsum(np.concatenate([[0.0], np.sum(x * x, axis=1)]))
        m = (c1[w:] - c1[:-w]) / w
        var = (c2[w:] - c2[:-w]) / w - np.sum(m * m, axis=1)
        return m, np.sqrt(np.maximum(var, 0.0))

    mg, dev_g = window_stats(gyr)
    _, dev_a = window_stats(acc)
    still[w - 1 :] = (dev_g < params.rest_gyr_dev) & (dev_a < params.rest_acc_dev)
    mean_gyr[w - 1 :] = mg
    return still, mean_gyr


class _Strapdown:
    """Gyroscope integration plus the accelerometer low-pass in the strapdown frame (floats)."""

    def __init__(self, q0, acc0, tau_s, dt):
        self.w, self.x, self.y, self.z = (float(v) for v in q0)
        self.dt = dt
        self.coef = _butterworth2(tau_s, dt)
        a = self.to_frame(acc0)
        # start the filter in steady state at the first sample
        self.x1 = self.x2 = self.y1 = self.y2 = a

    def turn(self, gx, gy, gz):
        """q <- q * exp(omega dt), omega in rad/s."""
        rx, ry, rz = gx * self.dt, gy * self.dt, gz * self.dt
        ang = math.sqrt(rx * rx + ry * ry + rz * rz)
        if ang < 1e-12:
            return
        s = math.sin(0.5 * ang) / ang
        dw, dx, dy, dz = math.cos(0.5 * ang), rx * s, ry * s, rz * s
        w, x, y, z = self.w, self.x, self.y, self.z
        w, x, y, z = (
            w * dw - x * dx - y * dy - z * dz,
            w * dx + x * dw + y * dz - z * dy,
            w * dy - x * dz + y * dw + z * dx,
            w * dz + x * dy - y * dx + z * dw,
        )
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        self.w, self.x, self.y, self.z = w / norm, x / norm, y / norm, z / norm

    def to_frame(self, v):
        """v (3 floats) from body to strapdown coordinates."""
        return _rotate((self.w, self.x, self.y, self.z), v)

    def lowpass(self, acc):
        """Feeds one accelerometer sample (body frame); returns the low-passed gravity (strapdown frame)."""
        b0, b1, b2, a1, a2 = self.coef
        x0 = self.to_frame(acc)
        y0 = tuple(
            b0 * p + b1 * q + b2 * r - a1 * s - a2 * u for p, q, r, s, u in zip(x0, self.x1, self.x2, self.y1, self.y2)
        )
        self.x2, self.x1, self.y2, self.y1 = self.x1, x0, self.y1, y0
        return y0


def _rotate(q, v):
    """v rotated by the unit quaternion q (tuples of floats)."""
    w, x, y, z = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (
        vx + 2.0 * (w * cx + y * cz - z * cy),
        vy + 2.0 * (w * cy + z * cx - x * cz),
        vz + 2.0 * (w * cz + x * cy - y * cx),
    )


def _mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _horizontal_turn(cx, cy):
    """Quaternion of the rotation vector (cx, cy, 0)."""
    ang = math.sqrt(cx * cx + cy * cy)
    if ang < 1e-15:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(0.5 * ang) / ang
    return (math.cos(0.5 * ang), cx * s, cy * s, 0.0)


def _normalized(q):
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


def _inclination_error(q_inc, lp):
    """(c_x, c_y): horizontal rotation vector that would make the gravity estimate ``lp`` point up.

    ``lp`` is low-passed gravity in the strapdown frame; turned into the earth frame by
    ``q_inc`` it should be +z. The correction turns it onto +z about the axis (a_y, -a_x, 0).
    """
    ax, ay, az = _rotate(q_inc, lp)
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / norm, ay / norm, az / norm
    s = math.hypot(ax, ay)
    if s < 1e-15:
        return 0.0, 0.0
    ang = math.atan2(s, az)
    return ay / s * ang, -ax / s * ang


class RestDetector:
    """``rest_windows`` one sample at a time: feed a sample, get (still, mean_gyr) for it.

    Keeps the running sums and the last ``w`` of them, so each sample costs the same
    subtractions ``rest_windows`` makes from its cumulative sums (the same floats, in the same
    order: its results are reproduced exactly).
    """

    def __init__(self, rate_hz: float, params: FusionParams = DEFAULT_PARAMS):
        self.params = params
        self.w = max(2, round(params.rest_window_s * rate_hz))
        # running sums (gyr, |gyr|^2, acc, |acc|^2) up to each of the last w + 1 samples
        self._sums = deque([((0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), 0.0)])

    def update(self, gyr, acc) -> tuple[bool, tuple[float, float, float]]:
        """(still, window mean of the gyroscope in rad/s) over the window ending at this sample."""
        g1, g2, a1, a2 = self._sums[-1]
        gx, gy, gz = (float(v) for v in gyr)
        ax, ay, az = (float(v) for v in acc)
        entry = ((g1[0] + gx, g1[1] + gy, g1[2] + gz), g2 + (gx * gx + gy * gy + gz * gz),
                 (a1[0] + ax, a1[1] + ay, a1[2] + az), a2 + (ax * ax + ay * ay + az * az))  # fmt: skip
        self._sums.append(entry)
        if len(self._sums) <= self.w:
            return False, (0.0, 0.0, 0.0)
        old = self._sums.popleft()
        w = self.w
        mean_g, dev_g = _window(entry[0], entry[1], old[0], old[1], w)
        _, dev_a = _window(entry[2], entry[3], old[2], old[3], w)
        return bool(dev_g < self.params.rest_gyr_dev and dev_a < self.params.rest_acc_dev), mean_g


def _window(s1, s2, o1, o2, w):
    """(mean (3 floats), RMS deviation) over a window from running sums, as ``rest_windows`` computes them."""
    m = ((s1[0] - o1[0]) / w, (s1[1] - o1[1]) / w, (s1[2] - o1[2]) / w)
    var = (s2 - o2) / w - (m[0] * m[0] + m[1] * m[1] + m[2] * m[2])
    return m, math.sqrt(max(var, 0.0))


class ComplementaryFilter:
    """The complementary filter, one sample at a time (``update`` returns the orientation w, x, y, z).

    ``still`` and ``mean_gyr`` are the rest detection's results for the sample (``RestDetector``
    or ``rest_windows``); the first sample only starts the low-pass.
    """

    def __init__(self, q0, acc0, rate_hz: float, gyro_bias=None, params: FusionParams = DEFAULT_PARAMS):
        self.params = params
        self.bias = np.zeros(3) if gyro_bias is None else np.asarray(gyro_bias, dtype=float).copy()
        dt = 1.0 / rate_hz
        self.k_bias = 1.0 - math.exp(-dt / params.rest_bias_tau_s)
        self.sd = _Strapdown(q0, acc0, params.tau_acc_s, dt)
        self.q_inc = (1.0, 0.0, 0.0, 0.0)
        self.started = False

    def update(self, gyr, acc, still: bool, mean_gyr) -> tuple[float, float, float, float]:
        mean_gyr = np.asarray(mean_gyr, dtype=float)
        bias = self.bias
        if still and np.linalg.norm(mean_gyr - bias) < self.params.rest_max_rate:
            bias += self.k_bias * (mean_gyr - bias)
        if self.started:
            self.sd.turn(gyr[0] - bias[0], gyr[1] - bias[1], gyr[2] - bias[2])
        self.started = True
        lp = self.sd.lowpass(acc)
        cx, cy = _inclination_error(self.q_inc, lp)
        self.q_inc = _normalized(_mul(_horizontal_turn(cx, cy), self.q_inc))
        return _mul(self.q_inc, (self.sd.w, self.sd.x, self.sd.y, self.sd.z))


class KalmanFilter:
    """The error-state Kalman filter, one sample at a time (``update`` returns the orientation w, x, y, z).

    ``still`` and ``mean_gyr`` as for ``ComplementaryFilter``. The 5 x 5 covariance is kept as
    plain floats: at one sample per call, numpy's fixed cost per operation on such small
    matrices outweighs the arithmetic (a live stream's every sample pays it).
    """

    def __init__(self, q0, acc0, rate_hz: float, gyro_bias=None, params: FusionParams = DEFAULT_PARAMS):
        self.params, self.dt = params, 1.0 / rate_hz
        self.bias = [0.0, 0.0, 0.0] if gyro_bias is None else [float(v) for v in gyro_bias]
        prior = params.bias_prior if gyro_bias is None else params.bias_prior_given
        self.sd = _Strapdown(q0, acc0, params.tau_acc_s, self.dt)
        self.q_inc = (1.0, 0.0, 0.0, 0.0)
        # the initial tilt comes from the accelerometer itself: a few degrees of uncertainty
        diagonal = [0.05**2, 0.05**2, prior**2, prior**2, prior**2]
        self.P = [[diagonal[i] if i == j else 0.0 for j in range(5)] for i in range(5)]
        self.Q_c = (params.gyr_noise * self.dt) ** 2
        self.Q_b = params.bias_walk**2 * self.dt
        self.R_acc = params.acc_noise**2
        self.R_rest = params.rest_bias_noise**2
        self.started = False

    def _predict(self, gyr):
        """Turns the strapdown frame and grows the covariance over one sample period:
        c <- c + A db with A = -dt [R]_xy, R the body-to-earth rotation."""
        b, P, dt, sd = self.bias, self.P, self.dt, self.sd
        sd.turn(gyr[0] - b[0], gyr[1] - b[1], gyr[2] - b[2])
        w, qx, qy, qz = _mul(self.q_inc, (sd.w, sd.x, sd.y, sd.z))
        A = ((-dt * (1 - 2 * (qy * qy + qz * qz)), -dt * (2 * (qx * qy - w * qz)), -dt * (2 * (qx * qz + w * qy))),
             (-dt * (2 * (qx * qy + w * qz)), -dt * (1 - 2 * (qx * qx + qz * qz)), -dt * (2 * (qy * qz - w * qx))))  # fmt: skip
        P2, P3, P4 = P[2], P[3], P[4]
        APbb = [[a0 * P2[j] + a1 * P3[j] + a2 * P4[j] for j in (2, 3, 4)] for a0, a1, a2 in A]
        cc = [[0.0, 0.0], [0.0, 0.0]]
        for i in range(2):  # P_cc + A P_bc + P_cb A^T + A P_bb A^T
            Ai, Pi, Mi = A[i], P[i], APbb[i]
            for j in range(2):
                Aj = A[j]
                x = Ai[0] * P2[j] + Ai[1] * P3[j] + Ai[2] * P4[j]
                y = Pi[2] * Aj[0] + Pi[3] * Aj[1] + Pi[4] * Aj[2]
                z = Mi[0] * Aj[0] + Mi[1] * Aj[1] + Mi[2] * Aj[2]
                cc[i][j] = Pi[j] + ((x + y) + z)
        for i in range(2):
            for j in range(3):
                P[i][2 + j] = P[2 + j][i] = P[i][2 + j] + APbb[i][j]
            P[i][0], P[i][1] = cc[i]
        P[0][0] += self.Q_c
        P[1][1] += self.Q_c
        for k in (2, 3, 4):
            P[k][k] += self.Q_b

    def _rest(self, m) -> list:
        """At rest the gyroscope reads its bias: the update by the measurement db = mean rate - bias; the error x (5)."""
        P, b, r = self.P, self.bias, self.R_rest
        (a, bb, c), (d, e, f), (g, h, k) = [[P[2 + i][2 + j] + (r if i == j else 0.0) for j in range(3)] for i in range(3)]
        det = a * (e * k - f * h) - bb * (d * k - f * g) + c * (d * h - e * g)
        inv = ((e * k - f * h) / det, (c * h - bb * k) / det, (bb * f - c * e) / det,
               (f * g - d * k) / det, (a * k - c * g) / det, (c * d - a * f) / det,
               (d * h - e * g) / det, (bb * g - a * h) / det, (a * e - bb * d) / det)  # fmt: skip
        K = [[Pi[2] * inv[j] + Pi[3] * inv[3 + j] + Pi[4] * inv[6 + j] for j in range(3)] for Pi in P]
        y = (m[0] - b[0], m[1] - b[1], m[2] - b[2])
        P2, P3, P4 = P[2][:], P[3][:], P[4][:]
        self.P = [[P[i][j] - (K[i][0] * P2[j] + K[i][1] * P3[j] + K[i][2] * P4[j]) for j in range(5)] for i in range(5)]
        return [Ki[0] * y[0] + Ki[1] * y[1] + Ki[2] * y[2] for Ki in K]

    def update(self, gyr, acc, still: bool, mean_gyr) -> tuple[float, float, float, float]:
        if self.started:
            self._predict(gyr)
        self.started = True
        b = self.bias
        m0, m1, m2 = (float(v) for v in mean_gyr)
        x = [0.0] * 5
        if still and math.sqrt((m0 - b[0]) ** 2 + (m1 - b[1]) ** 2 + (m2 - b[2]) ** 2) < self.params.rest_max_rate:
            x = self._rest((m0, m1, m2))
        lp = self.sd.lowpass(acc)
        # measurement of the inclination error, relative to the correction already in x
        zx, zy = _inclination_error(self.q_inc, lp)
        P, R = self.P, self.R_acc
        s00, s01, s11 = P[0][0] + R, P[0][1], P[1][1] + R
        det = s00 * s11 - s01 * s01
        i00, i01, i11 = s11 / det, -s01 / det, s00 / det
        K = [(Pi[0] * i00 + Pi[1] * i01, Pi[0] * i01 + Pi[1] * i11) for Pi in P]
        e0, e1 = zx - x[0], zy - x[1]
        x = [xi + (k0 * e0 + k1 * e1) for xi, (k0, k1) in zip(x, K)]
        # Joseph form (I - K H) P (I - K H)^T + R K K^T, with H the first two rows of the identity
        P0, P1 = P[0], P[1]
        M = [[Pi[j] - (k0 * P0[j] + k1 * P1[j]) for j in range(5)] for Pi, (k0, k1) in zip(P, K)]
        self.P = [[Mi[j] - (Mi[0] * K[j][0] + Mi[1] * K[j][1]) + R * (ki0 * K[j][0] + ki1 * K[j][1]) for j in range(5)]
                  for Mi, (ki0, ki1) in zip(M, K)]  # fmt: skip
        # reset: move the estimated errors into the nominal state
        self.q_inc = _normalized(_mul(_horizontal_turn(x[0], x[1]), self.q_inc))
        b[0] += x[2]
        b[1] += x[3]
        b[2] += x[4]
        sd = self.sd
        return _mul(self.q_inc, (sd.w, sd.x, sd.y, sd.z))


class VqfFilter:
    """The ``vqf`` package's 6-D filter, one sample at a time (needs the vqf package)."""

    def __init__(self, q0, acc0, rate_hz: float, gyro_bias=None, params: FusionParams = DEFAULT_PARAMS):
        try:
            from vqf import VQF
        except ImportError:
            raise ImportError("method='vqf' needs the optional package vqf (pip install vqf)") from None
        self._f = VQF(1.0 / rate_hz)
        if gyro_bias is not None:
            self._f.setBiasEstimate(np.asarray(gyro_bias, dtype=float), -1.0)

    def update(self, gyr, acc, still: bool, mean_gyr) -> tuple[float, float, float, float]:
        self._f.update(np.ascontiguousarray(gyr, dtype=float), np.ascontiguousarray(acc, dtype=float))
        return tuple(float(v) for v in self._f.getQuat6D())


FILTERS = {"kalman": KalmanFilter, "complementary": ComplementaryFilter, "vqf": VqfFilter}


def initial_tilt(acc, rate_hz):
    """Tilt quaternion (4,) from the mean accelerometer of the first 0.1 s: where the filters start."""
    m = max(1, round(0.1 * rate_hz))
    return Q.from_tilt(np.mean(np.asarray(acc, dtype=float)[:m], axis=0))


def _run(filter_class, gyr, acc, rate_hz, gyro_bias, params):
    gyr, acc = np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float)
    still, mean_gyr = rest_windows(gyr, acc, rate_hz, params)
    f = filter_class(initial_tilt(acc, rate_hz), acc[0], rate_hz, gyro_bias, params)
    out = np.empty((len(gyr), 4))
    for k in range(len(gyr)):
        out[k] = f.update(gyr[k], acc[k], still[k], mean_gyr[k])
    return out


def complementary(gyr, acc, rate_hz: float, gyro_bias=None, params: FusionParams = DEFAULT_PARAMS):
    """Complementary fusion; orientations (N, 4) w, x, y, z, z-up earth frame, zero initial heading."""
    return _run(ComplementaryFilter, gyr, acc, rate_hz, gyro_bias, params)


def kalman(gyr, acc, rate_hz: float, gyro_bias=None, params: FusionParams = DEFAULT_PARAMS):
    """Error-state Kalman fusion; orientations (N, 4) w, x, y, z, z-up earth frame, zero initial heading."""
    return _run(KalmanFilter, gyr, acc, rate_hz, gyro_bias, params)


def vqf_reference(gyr, acc, rate_hz: float, gyro_bias=None):
    """Orientations (N, 4) from the ``vqf`` package (6-D, no magnetometer), for comparison."""
    try:
        from vqf import VQF
    except ImportError:
        raise ImportError("method='vqf' needs the optional package vqf (pip install vqf)") from None
    f = VQF(1.0 / rate_hz)
    if gyro_bias is not None:
        f.setBiasEstimate(np.asarray(gyro_bias, dtype=float), -1.0)
    res = f.updateBatch(np.ascontiguousarray(gyr, dtype=float), np.ascontiguousarray(acc, dtype=float))
    return np.asarray(res["quat6D"])


def estimate_orientation(gyr, acc, rate_hz: float, method: str = "kalman", *, gyro_bias=None, params=None):
    """Orientation (N, 4) unit quaternions w, x, y, z (body to a z-up earth frame).

    gyr (N, 3) in rad/s and acc (N, 3) in m/s^2, sampled uniformly at ``rate_hz``; each
    gyroscope sample is taken as the mean rate over the period that ends at it, so row k is
    the orientation at sample k. ``gyro_bias`` (3,) rad/s, e.g. from ``calibrate``, is the
    starting bias estimate, refined at rest (and, for ``kalman``, in motion). Methods:
    ``"kalman"`` (default), ``"complementary"``, ``"vqf"`` (needs the vqf package). The
    heading starts at zero; without a magnetometer it is relative to the first samples.
    """
    gyr, acc = np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float)
    if gyr.ndim != 2 or gyr.shape[1] != 3 or acc.shape != gyr.shape:
        raise ValueError(f"gyr and acc must both be (N, 3), got {gyr.shape} and {acc.shape}")
    if len(gyr) == 0:
        return np.zeros((0, 4))
    if not (np.all(np.isfinite(gyr)) and np.all(np.isfinite(acc))):
        raise ValueError("gyr and acc must be finite (load files with load_recording, which bridges NaN)")
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    params = DEFAULT_PARAMS if params is None else params
    if method == "kalman":
        return kalman(gyr, acc, rate_hz, gyro_bias, params)
    if method == "complementary":
        return complementary(gyr, acc, rate_hz, gyro_bias, params)
    if method == "vqf":
        return vqf_reference(gyr, acc, rate_hz, gyro_bias)
    raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")


def roll_pitch_yaw(quat):
    """Roll, pitch, yaw (N, 3) in rad of orientations (N, 4) (see ``quaternion.to_euler``)."""
    return Q.to_euler(quat)


def roll_pitch_yaw_deg(quat):
    """Roll, pitch, yaw (N, 3) in degrees."""
    return np.rad2deg(Q.to_euler(quat))
