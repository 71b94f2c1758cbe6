"""A synthetic, Myo-like IMU on a human forearm, with the truth kept for checking.

The forearm rests at a reference pose, then reaches from pose to pose and holds each one.
Each reach is a minimum-jerk rotation (Flash and Hogan, J. Neurosci. 1985: the position
profile s = 10 tau^3 - 15 tau^4 + 6 tau^5 of human point-to-point movements), applied on
the rotation between the two poses; a slow postural sway of a fraction of a degree runs
throughout. The sensor sits ``lever_arm_m`` from the shoulder along the forearm, so the
accelerometer also feels the arm's linear acceleration.

Measurements imitate the Myo armband at about 50 Hz: timestamps jittered around the nominal
clock (and written in whole microseconds), a gyroscope with a constant bias, a random-walk
bias drift and white noise, an accelerometer with white noise, both quantised to the Myo's
raw steps (1/16 deg/s, 1/2048 g; quaternion 1/16384) and clipped at its full scales. Each
gyroscope sample is the mean rate over the period that ends at it (the rotation between two
samples divided by their spacing), as an averaging sensor reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.io import MYO_ACC_RANGE, MYO_ACC_SCALE, MYO_GYR_RANGE, MYO_GYR_SCALE, MYO_QUAT_SCALE
from snntd3_jax.imu.recording import GRAVITY, Limits, from_samples


@dataclass(frozen=True)
class SyntheticConfig:
    """What the synthetic stream looks like; angles in degrees for readability."""

    n_holds: int = 50  # holds after the initial rest
    rest_s: float = 5.0  # initial rest at the reference pose, for calibration
    hold_s: tuple[float, float] = (1.5, 3.0)  # hold durations, uniform, s
    reach_s: tuple[float, float] = (0.8, 1.5)  # reach durations, uniform, s
    azimuth_deg: tuple[float, float] = (-60.0, 60.0)  # forearm azimuth of the poses, relative to the rest
    elevation_deg: tuple[float, float] = (0.0, 60.0)  # forearm elevation above the horizontal
    roll_deg: tuple[float, float] = (-30.0, 30.0)  # twist about the forearm
    rest_elevation_deg: float = 20.0  # the reference pose: azimuth 0, this elevation, no roll
    min_step_deg: float = 10.0  # consecutive poses' forearm directions differ by at least this
    sway_deg: float = 0.1  # amplitude of the slow postural sway, per axis
    rate_hz: float = 50.0  # nominal sampling rate
    jitter_ms: float = 2.0  # std of the timestamp jitter (clipped at 3 std)
    gyro_noise_dps: float = 0.1  # white noise std per sample, deg/s
    gyro_bias_dps: float = 0.5  # std of the constant bias per axis, deg/s
    gyro_drift_dps: float = 0.005  # bias random walk, deg/s per sqrt(s)
    acc_noise_g: float = 0.003  # white noise std per sample, g
    lever_arm_m: float = 0.3  # sensor distance from the shoulder along the forearm
    quantize: bool = True  # Myo raw steps and full scales


@dataclass(frozen=True, eq=False)
class SyntheticTruth:
    """The truth behind a synthetic recording, on the recording's clock."""

    t: np.ndarray  # (N,) s, the recording's sample times
    quat: np.ndarray  # (N, 4) true orientation, body to earth (z up), heading 0 at the reference pose
    gyro_bias: np.ndarray  # (N, 3) true gyroscope bias, rad/s
    rest: np.ndarray  # (2,) start and end of the initial rest, s
    holds: np.ndarray  # (K, 2) start and end of each hold after the rest, s
    poses: np.ndarray  # (K + 1, 3) azimuth, elevation, roll in rad; row 0 is the reference pose
    pose_quat: np.ndarray  # (K + 1, 4) orientation of each pose (without sway)
    config: SyntheticConfig = field(default_factory=SyntheticConfig)


@dataclass(frozen=True, eq=False)
class RawStream:
    """The raw, jittered measurements before resampling, in SI units."""

    t: np.ndarray  # (M,) s, jittered, whole microseconds
    gyr: np.ndarray  # (M, 3) rad/s
    acc: np.ndarray  # (M, 3) m/s^2
    quat: np.ndarray  # (M, 4) the "device" quaternion: truth, quantised


def pose_quaternion(azimuth, elevation, roll):
    """Orientation (..., 4) whose body x axis points at (azimuth, elevation), turned by roll about it (rad)."""
    # yaw about z, then pitch about y (negative pitch lifts x), then roll about x
    return Q.from_euler(roll, -np.asarray(elevation, dtype=float), azimuth)


class _Trajectory:
    """The true orientation as a function of time (vectorised)."""

    def __init__(self, rng, cfg: SyntheticConfig):
        poses = [(0.0, math.radians(cfg.rest_elevation_deg), 0.0)]
        deg = np.deg2rad
        while len(poses) < cfg.n_holds + 1:
            pose = (
                rng.uniform(*deg(cfg.azimuth_deg)),
                rng.uniform(*deg(cfg.elevation_deg)),
                rng.uniform(*deg(cfg.roll_deg)),
            )
            a = Q.rotate(pose_quaternion(*poses[-1]), [1.0, 0.0, 0.0])
            b = Q.rotate(pose_quaternion(*pose), [1.0, 0.0, 0.0])
            if math.degrees(math.acos(np.clip(a @ b, -1.0, 1.0))) >= cfg.min_step_deg:
                poses.append(pose)
        self.poses = np.asarray(poses)
        self.pose_quat = pose_quaternion(self.poses[:, 0], self.poses[:, 1], self.poses[:, 2])

        # segments: rest, then (reach, hold) per pose
        starts, durations, q_from, rotvecs, holds = [0.0], [cfg.rest_s], [self.pose_quat[0]], [np.zeros(3)], []
        t = cfg.rest_s
        for i in range(1, len(poses)):
            reach, hold = rng.uniform(*cfg.reach_s), rng.uniform(*cfg.hold_s)
            q_a, q_b = self.pose_quat[i - 1], self.pose_quat[i]
            starts += [t, t + reach]
            durations += [reach, hold]
            q_from += [q_a, q_b]
            rotvecs += [Q.to_rotvec(Q.multiply(Q.conjugate(q_a), q_b)), np.zeros(3)]
            holds.append((t + reach, t + reach + hold))
            t += reach + hold
        self.starts, self.durations = np.asarray(starts), np.asarray(durations)
        self.q_from, self.rotvecs = np.asarray(q_from), np.asarray(rotvecs)
        self.rest = np.array([0.0, cfg.rest_s])
        self.holds = np.asarray(holds).reshape(-1, 2)
        self.end_s = t

        # sway: two slow sinusoids per axis with random phases
        self.sway_amp = math.radians(cfg.sway_deg) / math.sqrt(2.0)
        self.sway_freq = rng.uniform(0.15, 0.6, size=(2, 3))
        self.sway_phase = rng.uniform(0.0, 2.0 * math.pi, size=(2, 3))

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 1)
        tau = np.clip((t - self.starts[i]) / self.durations[i], 0.0, 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)  # minimum jerk
        base = Q.multiply(self.q_from[i], Q.from_rotvec(s[..., None] * self.rotvecs[i]))
        sway = self.sway_amp * np.sum(
            np.sin(2.0 * np.pi * self.sway_freq * t[..., None, None] + self.sway_phase), axis=-2
        )
        return Q.multiply(base, Q.from_rotvec(sway))


def _quantize(x, step):
    return np.round(x / step) * step


def _measure(rng, cfg: SyntheticConfig, traj: _Trajectory):
    """Raw stream and the true bias at its sample times."""
    period = 1.0 / cfg.rate_hz
    if 3.0 * cfg.jitter_ms * 1e-3 >= 0.5 * period:
        raise ValueError(f"jitter_ms={cfg.jitter_ms} too large for {cfg.rate_hz} Hz: timestamps could reorder")
    n = math.floor(traj.end_s * cfg.rate_hz) + 1
    jitter = np.clip(rng.normal(0.0, cfg.jitter_ms * 1e-3, n), -3e-3 * cfg.jitter_ms, 3e-3 * cfg.jitter_ms)
    t = np.round((np.arange(n) * period + jitter) * 1e6) * 1e-6  # whole microseconds

    q = traj(t)
    q_prev = traj(np.concatenate([[t[0] - period], t[:-1]]))
    spacing = np.diff(np.concatenate([[t[0] - period], t]))
    true_rate = Q.to_rotvec(Q.multiply(Q.conjugate(q_prev), q)) / spacing[:, None]

    # sensor position: lever arm along the forearm (body x) from the shoulder pivot
    h = 2e-3
    pos = lambda tt: cfg.lever_arm_m * Q.rotate(traj(tt), [1.0, 0.0, 0.0])
    lin_acc = (pos(t + h) - 2.0 * pos(t) + pos(t - h)) / h**2
    specific_force = lin_acc + np.array([0.0, 0.0, GRAVITY])
    acc_true = np.einsum("nji,nj->ni", Q.to_matrix(q), specific_force)  # R^T f: earth to body

    bias0 = np.deg2rad(rng.normal(0.0, cfg.gyro_bias_dps, 3))
    walk = np.deg2rad(cfg.gyro_drift_dps) * np.sqrt(spacing)[:, None] * rng.normal(size=(n, 3))
    bias = bias0 + np.cumsum(walk, axis=0)
    gyr = true_rate + bias + np.deg2rad(cfg.gyro_noise_dps) * rng.normal(size=(n, 3))
    acc = acc_true + cfg.acc_noise_g * GRAVITY * rng.normal(size=(n, 3))
    quat = q.copy()
    if cfg.quantize:
        gyr = np.clip(_quantize(gyr, np.deg2rad(1.0 / MYO_GYR_SCALE)), -MYO_GYR_RANGE, MYO_GYR_RANGE)
        acc = np.clip(_quantize(acc, GRAVITY / MYO_ACC_SCALE), -MYO_ACC_RANGE, MYO_ACC_RANGE)
        quat = _quantize(quat, 1.0 / MYO_QUAT_SCALE)
    return RawStream(t=t, gyr=gyr, acc=acc, quat=quat), bias


def synthetic_stream(seed: int = 0, config: SyntheticConfig = SyntheticConfig()):
    """(raw stream, trajectory (a function of time giving the true orientation), true bias (M, 3)) for a seed."""
    rng = np.random.default_rng(seed)
    traj = _Trajectory(rng, config)
    raw, bias = _measure(rng, config, traj)
    return raw, traj, bias


def synthetic_recording(seed: int = 0, config: SyntheticConfig | None = None, **overrides):
    """(Recording, SyntheticTruth): a seeded synthetic Myo-like recording and its truth.

    The raw jittered stream goes through the same checks and uniform resampling as a file
    (``recording.from_samples``, at ``config.rate_hz``); the truth is evaluated on the
    recording's clock. Keyword arguments override fields of ``config``.
    """
    config = SyntheticConfig(**{**(config or SyntheticConfig()).__dict__, **overrides})
    raw, traj, bias = synthetic_stream(seed, config)
    limits = Limits(gyr_range=MYO_GYR_RANGE, acc_range=MYO_ACC_RANGE) if config.quantize else Limits()
    rec = from_samples(
        raw.t,
        raw.gyr,
        raw.acc,
        raw.quat,
        source=f"synthetic(seed={seed})",
        fmt="synthetic",
        rate_hz=config.rate_hz,
        limits=limits,
    )
    t_abs = rec.t + rec.t_start_s
    truth = SyntheticTruth(
        t=rec.t,
        quat=traj(t_abs),
        gyro_bias=np.stack([np.interp(t_abs, raw.t, bias[:, i]) for i in range(3)], axis=1),
        rest=traj.rest - rec.t_start_s,
        holds=traj.holds - rec.t_start_s,
        poses=traj.poses,
        pose_quat=traj.pose_quat,
        config=config,
    )
    return rec, truth
