"""Quaternion helpers: the algebra every IMU filter here is built on."""

import numpy as np
import pytest

from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.synthetic import pose_quaternion


@pytest.fixture
def random_quats():
    return Q.normalize(np.random.default_rng(0).normal(size=(500, 4)))


def test_rotation_matches_matrix_and_sandwich_product(random_quats):
    v = np.random.default_rng(1).normal(size=(500, 3))
    sandwich = Q.multiply(
        Q.multiply(random_quats, np.concatenate([np.zeros((500, 1)), v], axis=1)), Q.conjugate(random_quats)
    )
    np.testing.assert_allclose(Q.rotate(random_quats, v), sandwich[:, 1:], atol=1e-12)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", Q.to_matrix(random_quats), v), sandwich[:, 1:], atol=1e-12)


def test_rotvec_and_euler_round_trips(random_quats):
    r = Q.to_rotvec(random_quats)
    assert np.all(np.linalg.norm(r, axis=1) <= np.pi + 1e-12)
    assert np.max(Q.angle_between(Q.from_rotvec(r), random_quats)) < 1e-9
    rpy = Q.to_euler(random_quats)
    assert np.max(Q.angle_between(Q.from_euler(*rpy.T), random_quats)) < 1e-9
    # tiny rotations stay exact (no 0/0)
    np.testing.assert_allclose(Q.to_rotvec(Q.from_rotvec([1e-10, 0, 0])), [1e-10, 0, 0], rtol=1e-6)


def test_from_tilt_maps_gravity_up_without_twist():
    acc = np.random.default_rng(2).normal(size=(200, 3)) * 5.0
    q = Q.from_tilt(acc)
    up = Q.rotate(q, acc / np.linalg.norm(acc, axis=1, keepdims=True))
    np.testing.assert_allclose(up, np.tile([0, 0, 1.0], (200, 1)), atol=1e-12)
    assert np.all(np.abs(q[:, 3]) < 1e-12)  # no rotation component about z
    assert Q.angle(Q.from_tilt([0.0, 0.0, -9.81])) == pytest.approx(np.pi)  # upside down is handled


def test_heading_offset_removal_recovers_a_constant_yaw(random_quats):
    turned = Q.multiply(Q.about_z(0.7), random_quats)
    aligned, offset = Q.remove_heading_offset(random_quats, turned)
    assert offset == pytest.approx(0.7)
    assert np.max(Q.angle_between(aligned, turned)) < 1e-9


def test_pose_quaternion_points_the_forearm():
    q = pose_quaternion(np.deg2rad(30.0), np.deg2rad(20.0), np.deg2rad(45.0))
    d = Q.rotate(q, [1.0, 0.0, 0.0])
    el, az = np.deg2rad(20.0), np.deg2rad(30.0)
    np.testing.assert_allclose(d, [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], atol=1e-12)
    roll, pitch, yaw = Q.to_euler(q)
    assert (roll, pitch, yaw) == pytest.approx((np.deg2rad(45.0), -el, az))
