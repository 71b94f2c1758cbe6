"""Hold detection: low angular rate for at least 0.5 s."""

import numpy as np
import pytest

from snntd3_jax.imu import calibrate, detect_holds, synthetic_recording


@pytest.fixture(scope="module")
def default():
    return synthetic_recording(seed=0)


def test_finds_every_synthetic_hold(default):
    rec, truth = default
    bias = calibrate(rec).gyro_bias
    holds = detect_holds(rec.t, rec.gyr, gyro_bias=bias)
    assert len(holds) == len(truth.holds) + 1  # and the calibration rest
    np.testing.assert_allclose(holds[0], truth.rest, atol=0.25)
    # the tail of a minimum-jerk reach is already slow: holds start a little early
    np.testing.assert_allclose(holds[1:, 0], truth.holds[:, 0], atol=0.2)
    np.testing.assert_allclose(holds[1:, 1], truth.holds[:, 1], atol=0.25)


def test_minimum_duration_and_threshold():
    t = np.arange(0.0, 10.0, 0.02)
    speed = np.full_like(t, 0.5)  # 29 deg/s: moving
    speed[(t >= 2.0) & (t < 2.3)] = 0.0  # 0.3 s pause: too short
    speed[(t >= 5.0) & (t < 6.0)] = 0.0  # 1 s hold
    gyr = np.stack([speed, np.zeros_like(t), np.zeros_like(t)], axis=1)
    holds = detect_holds(t, gyr, smooth_s=0.0)
    np.testing.assert_allclose(holds, [[5.0, 5.98]], atol=1e-9)
    assert len(detect_holds(t, gyr, smooth_s=0.0, min_duration_s=0.2)) == 2
    # a bias below the threshold would hide motion; subtracting it restores the holds
    assert len(detect_holds(t, gyr + [0.0, 0.0, 0.2], gyro_bias=[0.0, 0.0, 0.2], smooth_s=0.0)) == 1
    assert len(detect_holds(t, gyr + [0.0, 0.0, 0.2], smooth_s=0.0)) == 0
