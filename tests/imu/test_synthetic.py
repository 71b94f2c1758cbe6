"""The synthetic Myo-like stream: its shape, its sensors, and that its truth is consistent."""

import numpy as np
import pytest

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu import synthetic_recording
from snntd3_jax.imu.recording import GRAVITY
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream


@pytest.fixture(scope="module")
def default():
    return synthetic_recording(seed=0)


def test_default_stream_shape(default):
    rec, truth = default
    cfg = SyntheticConfig()
    assert rec.rate_hz == 50.0 and rec.fmt == "synthetic" and rec.warnings == ()
    assert len(truth.holds) >= 50
    durations = np.diff(truth.holds, axis=1)[:, 0]
    assert np.all((durations >= cfg.hold_s[0]) & (durations <= cfg.hold_s[1]))
    reaches = truth.holds[:, 0] - np.concatenate([[truth.rest[1]], truth.holds[:-1, 1]])
    assert np.all((reaches >= cfg.reach_s[0] - 1e-9) & (reaches <= cfg.reach_s[1] + 1e-9))
    # starts with the calibration rest, ends with the last hold
    assert truth.rest[1] - truth.rest[0] == pytest.approx(cfg.rest_s)
    assert abs(truth.rest[0]) < 0.01 and truth.holds[-1, 1] == pytest.approx(rec.t[-1], abs=0.03)
    assert truth.quat.shape == (rec.n, 4) and truth.gyro_bias.shape == (rec.n, 3)


def test_seeded(default):
    rec, truth = default
    again, truth2 = synthetic_recording(seed=0)
    np.testing.assert_array_equal(rec.gyr, again.gyr)
    np.testing.assert_array_equal(truth.holds, truth2.holds)
    other, _ = synthetic_recording(seed=1)
    assert other.n != rec.n or not np.array_equal(other.gyr, rec.gyr)


def test_myo_quantisation_and_jittered_clock():
    raw, _, _ = synthetic_stream(4, SyntheticConfig(n_holds=3))
    steps_gyr = np.rad2deg(raw.gyr) * 16.0
    steps_acc = raw.acc / GRAVITY * 2048.0
    np.testing.assert_allclose(steps_gyr, np.round(steps_gyr), atol=1e-6)
    np.testing.assert_allclose(steps_acc, np.round(steps_acc), atol=1e-6)
    np.testing.assert_allclose(raw.quat * 16384.0, np.round(raw.quat * 16384.0), atol=1e-6)
    dt = np.diff(raw.t)
    assert np.all(dt > 0) and 1e-3 < dt.std() < 5e-3 and abs(dt.mean() - 0.02) < 1e-4
    np.testing.assert_allclose(raw.t * 1e6, np.round(raw.t * 1e6), atol=1e-3)  # whole microseconds


def test_gyroscope_integrates_to_the_truth(default):
    rec, truth = default
    q = np.empty((rec.n, 4))
    q[0] = truth.quat[0]
    rate = rec.gyr - truth.gyro_bias  # the noise stays in
    for k in range(1, rec.n):
        q[k] = Q.multiply(q[k - 1], Q.from_rotvec(rate[k] / rec.rate_hz))
    # a minute of integration of noise and quantisation only
    assert np.rad2deg(Q.angle_between(q[:3000], truth.quat[:3000]).max()) < 1.0


def test_accelerometer_sees_gravity_at_the_holds(default):
    rec, truth = default
    for start, end in truth.holds[:10]:
        i = np.flatnonzero((rec.t > start + 0.2) & (rec.t < end - 0.2))
        up_body = Q.rotate(Q.conjugate(truth.quat[i]), [0.0, 0.0, 1.0])
        measured = rec.acc[i] / np.linalg.norm(rec.acc[i], axis=1, keepdims=True)
        assert np.rad2deg(np.arccos(np.clip(np.sum(up_body * measured, axis=1), -1, 1))).mean() < 0.5
        assert np.linalg.norm(rec.acc[i], axis=1).mean() == pytest.approx(GRAVITY, rel=0.01)


def test_reaches_move_the_forearm_and_feel_linear_acceleration(default):
    rec, truth = default
    speed = np.rad2deg(np.linalg.norm(rec.gyr - truth.gyro_bias, axis=1))
    in_hold = np.zeros(rec.n, dtype=bool)
    for start, end in truth.holds:
        in_hold |= (rec.t >= start) & (rec.t <= end)
    assert np.percentile(speed[in_hold], 99) < 3.0  # holds sway by a fraction of a degree
    assert speed.max() > 40.0  # reaches are human-fast
    assert np.abs(np.linalg.norm(rec.acc, axis=1) - GRAVITY).max() > 0.3  # the lever arm shows
