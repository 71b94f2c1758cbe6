"""Orientation to targets: azimuth from yaw, elevation from pitch, always inside the trained shell."""

import numpy as np
import pytest

from envs import task
from snntd3_jax.imu import imu_targets, in_workspace, orientation_to_targets, synthetic_recording
from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.mapping import clamp_to_workspace, forearm_angles, lowest_elevation
from snntd3_jax.imu.synthetic import pose_quaternion

SHOULDER = np.asarray(task.SHOULDER)


def test_pose_maps_to_the_spherical_target():
    az, el = np.deg2rad(30.0), np.deg2rad(20.0)
    q = pose_quaternion(az, el, np.deg2rad(40.0))[None]
    target = orientation_to_targets(q, radius=0.15)[0]
    expect = SHOULDER + 0.15 * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    np.testing.assert_allclose(target, expect, atol=1e-12)
    # azimuth is the yaw and elevation the negative pitch of the forearm
    _, pitch, yaw = Q.to_euler(q[0])
    got_az, got_el = forearm_angles(q)
    assert (got_az[0], got_el[0]) == pytest.approx((yaw, -pitch))


def test_azimuth_is_relative_to_the_reference_pose():
    rng = np.random.default_rng(0)
    q = pose_quaternion(rng.uniform(-1, 1, 50), rng.uniform(0, 1, 50), rng.uniform(-1, 1, 50))
    ref = pose_quaternion(0.3, 0.2, 0.1)
    turn = Q.about_z(1.234)  # an unknown heading common to both, as without a magnetometer
    a = orientation_to_targets(q, ref)
    b = orientation_to_targets(Q.multiply(turn, q), Q.multiply(turn, ref))
    np.testing.assert_allclose(a, b, atol=1e-12)
    # the reference pose itself points along the robot's +x
    d = orientation_to_targets(ref[None], ref)[0] - SHOULDER
    assert abs(d[1]) < 1e-12 and d[0] > 0


def test_roll_about_the_forearm_does_not_move_the_target():
    a = orientation_to_targets(pose_quaternion(0.4, 0.3, np.linspace(-1.5, 1.5, 7)))
    np.testing.assert_allclose(a, np.tile(a[0], (7, 1)), atol=1e-12)


def test_any_orientation_lands_in_the_workspace():
    q = Q.normalize(np.random.default_rng(1).normal(size=(20000, 4)))
    for radius in (0.01, 0.08, 0.15, 0.19, 0.5):
        targets = orientation_to_targets(q, radius=radius)
        assert np.all(in_workspace(targets))
        assert np.all(targets[:, 2] >= task.TARGET_MIN_HEIGHT - 1e-12)


def test_clamps_at_each_boundary():
    down = orientation_to_targets(pose_quaternion(0.0, -1.2, 0.0)[None], radius=0.12)[0]
    assert down[2] == pytest.approx(task.TARGET_MIN_HEIGHT)  # the floor margin
    up = orientation_to_targets(pose_quaternion(0.0, 1.5, 0.0)[None], radius=0.12)[0]
    assert np.arcsin((up[2] - SHOULDER[2]) / 0.12) == pytest.approx(task.TARGET_MAX_ELEVATION)
    far = orientation_to_targets(pose_quaternion(0.0, 0.2, 0.0)[None], radius=0.5)[0]
    assert np.linalg.norm(far - SHOULDER) == pytest.approx(task.TARGET_R_MAX)
    # a clamped point is a target training could have drawn: its uniform preimage exists
    assert lowest_elevation(0.12) == pytest.approx(np.arcsin((task.TARGET_MIN_HEIGHT - SHOULDER[2]) / 0.12))
    pts = np.random.default_rng(2).normal(scale=0.3, size=(5000, 3))
    assert np.all(in_workspace(clamp_to_workspace(pts)))


def test_gains_and_offsets():
    q = pose_quaternion(np.deg2rad(20.0), np.deg2rad(10.0), 0.0)[None]
    t = orientation_to_targets(
        q, radius=0.15, azimuth_gain=2.0, azimuth_offset=np.deg2rad(5.0), elevation_offset=np.deg2rad(10.0)
    )[0]
    d = t - SHOULDER
    assert np.rad2deg(np.arctan2(d[1], d[0])) == pytest.approx(45.0)
    assert np.rad2deg(np.arcsin(d[2] / 0.15)) == pytest.approx(20.0)


def test_synthetic_stream_targets_follow_the_true_poses():
    rec, truth = synthetic_recording(seed=2, n_holds=12)
    stream = imu_targets(rec)
    assert np.all(in_workspace(stream.targets))
    true_targets = orientation_to_targets(truth.quat, truth.pose_quat[0])
    in_hold = np.zeros(rec.n, dtype=bool)
    for start, end in truth.holds:
        in_hold |= (rec.t >= start) & (rec.t <= end)
    miss_mm = 1e3 * np.linalg.norm(stream.targets - true_targets, axis=1)
    # measured 0.8 mm median, 2.1 mm p95: half a degree at 0.135 m is 1.2 mm
    assert np.median(miss_mm[in_hold]) < 2.0
    assert np.percentile(miss_mm[in_hold], 95) < 4.5
