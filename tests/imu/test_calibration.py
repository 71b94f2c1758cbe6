"""Calibration from the first rest: the gyroscope bias goes, the reference pose is the rest pose."""

import numpy as np
import pytest

from snntd3_jax.imu import CalibrationError, ImuFormatError, calibrate, estimate_orientation, synthetic_recording
from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.recording import from_samples


@pytest.fixture(scope="module")
def biased():
    # a large bias, 2 deg/s per axis std, so that leaving it in is obvious
    return synthetic_recording(seed=5, n_holds=15, gyro_bias_dps=2.0)


def strapdown(gyr, q0, rate_hz):
    """Plain gyroscope integration, no accelerometer: any bias left turns straight into drift."""
    q = np.empty((len(gyr), 4))
    q[0] = q0
    for k in range(1, len(gyr)):
        q[k] = Q.multiply(q[k - 1], Q.from_rotvec(gyr[k] / rate_hz))
    return q


def test_bias_estimate_matches_the_truth(biased):
    rec, truth = biased
    cal = calibrate(rec)
    at_rest = (truth.t >= cal.rest_start_s) & (truth.t <= cal.rest_end_s)
    true_bias = truth.gyro_bias[at_rest].mean(axis=0)
    assert np.linalg.norm(true_bias) > np.deg2rad(1.0)  # there is something to remove
    assert np.rad2deg(np.linalg.norm(cal.gyro_bias - true_bias)) < 0.1
    # the rest found is the synthetic one (5 s at the start)
    assert cal.rest_start_s == pytest.approx(truth.rest[0], abs=0.05)
    assert cal.rest_end_s == pytest.approx(truth.rest[1], abs=0.3)


def test_removing_the_bias_stops_the_drift(biased):
    rec, truth = biased
    cal = calibrate(rec)
    raw = strapdown(rec.gyr, truth.quat[0], rec.rate_hz)
    fixed = strapdown(rec.gyr - cal.gyro_bias, truth.quat[0], rec.rate_hz)
    drift_raw = np.rad2deg(Q.angle_between(raw, truth.quat)[-1])
    drift_fixed = np.rad2deg(Q.angle_between(fixed, truth.quat)[-1])
    assert drift_raw > 30.0  # a minute of 2 deg/s
    assert drift_fixed < 3.0


def test_reference_pose_is_the_rest_pose(biased):
    rec, truth = biased
    cal = calibrate(rec)
    # from the accelerometer: the tilt is the rest pose's, the heading zero by convention
    assert np.rad2deg(Q.angle_between(cal.reference_quat, truth.pose_quat[0])) < 0.5
    # from an estimate: the mean orientation over the rest
    q = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, gyro_bias=cal.gyro_bias)
    with_estimate = calibrate(rec, q)
    assert np.rad2deg(Q.angle_between(with_estimate.reference_quat, truth.pose_quat[0])) < 0.5
    np.testing.assert_allclose(
        cal.gravity / np.linalg.norm(cal.gravity), Q.rotate(Q.conjugate(truth.pose_quat[0]), [0, 0, 1]), atol=0.01
    )


def test_no_rest_period_is_a_one_line_error():
    t = np.arange(0.0, 20.0, 0.02)
    rate = 0.8 * np.sin(2 * np.pi * 0.5 * t)  # the arm never stops swinging
    gyr = np.stack([np.zeros_like(t), rate, np.zeros_like(t)], axis=1)
    angle = np.cumsum(rate) * 0.02
    acc = 9.81 * np.stack([-np.sin(angle), np.zeros_like(t), np.cos(angle)], axis=1)
    rec = from_samples(t, gyr, acc, source="swing.csv", fmt="si")
    with pytest.raises(CalibrationError) as info:
        calibrate(rec)
    assert isinstance(info.value, ImuFormatError)
    assert str(info.value).startswith("swing.csv: no rest period of at least 1 s") and "\n" not in str(info.value)
