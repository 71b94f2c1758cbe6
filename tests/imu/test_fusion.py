"""Orientation fusion: BROAD ground truth, synthetic truth, 3-D rotation, the method switch."""

from tests.helpers import DATA
import sys

import numpy as np
import pytest

from snntd3_jax.imu import (
    calibrate,
    estimate_orientation,
    load_recording,
    orientation_errors,
    rms_error_deg,
    roll_pitch_yaw,
    roll_pitch_yaw_deg,
    synthetic_recording,
)
from snntd3_jax.imu import quaternion as Q

BROAD_EXCERPT = DATA / "broad_03_excerpt_50hz.h5"
# measured 1.41 (kalman) and 1.49 (complementary) degrees; vqf gives 1.47 on the same excerpt
BROAD_BOUND_DEG = 2.0


@pytest.fixture(scope="module")
def broad():
    pytest.importorskip("h5py")
    return load_recording(BROAD_EXCERPT)


@pytest.fixture(scope="module")
def synthetic():
    return synthetic_recording(seed=11, n_holds=20)


@pytest.mark.parametrize("method", ["kalman", "complementary"])
def test_broad_excerpt_error_bound(broad, method):
    q = estimate_orientation(broad.gyr, broad.acc, broad.rate_hz, method=method)
    assert rms_error_deg(q, broad.quat, broad.movement) < BROAD_BOUND_DEG


def test_gyroscope_alone_is_worse_on_broad(broad):
    """The accelerometer matters: without its correction (an enormous low-pass) the tilt drifts."""
    from snntd3_jax.imu.fusion import FusionParams

    fused = estimate_orientation(broad.gyr, broad.acc, broad.rate_hz, method="complementary")
    no_acc = estimate_orientation(
        broad.gyr, broad.acc, broad.rate_hz, method="complementary", params=FusionParams(tau_acc_s=1e6)
    )
    # measured 1.96 against 1.49 degrees over this one minute; the gap grows with time
    assert rms_error_deg(no_acc, broad.quat, broad.movement) > 1.2 * rms_error_deg(fused, broad.quat, broad.movement)


@pytest.mark.parametrize("method", ["kalman", "complementary"])
def test_synthetic_tracks_truth(synthetic, method):
    rec, truth = synthetic
    bias = calibrate(rec).gyro_bias
    q = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, method=method, gyro_bias=bias)
    assert q.shape == (rec.n, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    errors, offset = orientation_errors(q, truth.quat)
    assert np.rad2deg(np.sqrt(np.mean(errors**2))) < 1.5
    assert np.rad2deg(np.max(errors)) < 3.0
    # the heading starts at the truth's (both zero at the reference pose) and stays close
    assert abs(np.rad2deg(offset)) < 3.0


def test_kalman_learns_the_bias_without_calibration(synthetic):
    rec, truth = synthetic
    q = estimate_orientation(rec.gyr, rec.acc, rec.rate_hz, method="kalman")
    errors, _ = orientation_errors(q, truth.quat)
    assert np.rad2deg(np.sqrt(np.mean(errors**2))) < 1.5


def tumble(rate_dps=90.0, seconds=8.0, rate_hz=50.0):
    """Exact gyroscope and accelerometer for a body tumbling about a tilted axis (through +-90 pitch)."""
    n = int(seconds * rate_hz)
    axis = np.array([0.05, 1.0, 0.1]) / np.linalg.norm([0.05, 1.0, 0.1])
    omega = np.deg2rad(rate_dps) * axis
    q = Q.from_rotvec(np.arange(n)[:, None] * omega / rate_hz)  # constant body rate: q_k = exp(k w dt)
    gyr = np.tile(omega, (n, 1))
    acc = np.einsum("nji,j->ni", Q.to_matrix(q), [0.0, 0.0, 9.81])
    return gyr, acc, q, rate_hz


@pytest.mark.parametrize("method", ["kalman", "complementary"])
def test_full_3d_rotation_through_vertical(method):
    """Quaternion filters have no gimbal lock: two full tumbles through pitch +-90 degrees."""
    gyr, acc, q_true, rate = tumble()
    assert np.max(np.abs(roll_pitch_yaw_deg(q_true)[:, 1])) > 85.0  # the path does pass the singularity
    q = estimate_orientation(gyr, acc, rate, method=method)
    assert np.rad2deg(np.max(Q.angle_between(q, q_true))) < 0.5


def test_euler_output_helpers():
    q = Q.from_euler(np.deg2rad(10.0), np.deg2rad(-20.0), np.deg2rad(30.0))
    np.testing.assert_allclose(roll_pitch_yaw_deg(q[None]), [[10.0, -20.0, 30.0]], atol=1e-9)
    np.testing.assert_allclose(roll_pitch_yaw(q[None]), np.deg2rad([[10.0, -20.0, 30.0]]), atol=1e-12)


def test_input_checks():
    gyr, acc = np.zeros((10, 3)), np.tile([0.0, 0.0, 9.81], (10, 1))
    with pytest.raises(ValueError, match="method must be one of"):
        estimate_orientation(gyr, acc, 50.0, method="madgwick")
    bad = gyr.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        estimate_orientation(bad, acc, 50.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        estimate_orientation(gyr[:, :2], acc, 50.0)


def test_vqf_reference_or_a_clear_error(broad, monkeypatch):
    try:
        import vqf  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install vqf"):
            estimate_orientation(broad.gyr, broad.acc, broad.rate_hz, method="vqf")
        return
    q = estimate_orientation(broad.gyr, broad.acc, broad.rate_hz, method="vqf")
    assert rms_error_deg(q, broad.quat, broad.movement) < BROAD_BOUND_DEG
    monkeypatch.setitem(sys.modules, "vqf", None)  # as if not installed
    with pytest.raises(ImportError, match="pip install vqf"):
        estimate_orientation(broad.gyr, broad.acc, broad.rate_hz, method="vqf")
