"""The task functions shared by both backends: kinematics, collisions, targets, reward."""

import mujoco
import numpy as np
import pytest

import envs
from envs import task


def test_forward_kinematics_matches_mujoco_sites():
    model = envs.load_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(50):
        data.qpos[:] = rng.uniform(-3, 3, 3)
        mujoco.mj_forward(model, data)
        elbow, tip = task.forward_kinematics(data.qpos.copy(), np)
        np.testing.assert_allclose(elbow, data.site("elbow").xpos, atol=1e-12)
        np.testing.assert_allclose(tip, data.site("fingertip").xpos, atol=1e-12)


def test_ten_thousand_targets_inside_reach_and_above_floor():
    u = np.random.default_rng(1).random((10_000, 3))
    targets = task.target_from_uniform(u, np)
    r = np.linalg.norm(targets - np.asarray(task.SHOULDER), axis=1)
    assert np.all(r >= task.TARGET_R_MIN - 1e-9) and np.all(r <= task.TARGET_R_MAX + 1e-9)
    # reachable by the two links: |l1 - l2| <= r <= l1 + l2
    assert np.all(r < task.REACH) and np.all(r > abs(task.LINK1_LENGTH - task.FINGERTIP_OFFSET))
    assert np.all(targets[:, 2] >= task.TARGET_MIN_HEIGHT - 1e-9)
    # the samples cover the shell: all azimuth quadrants and both sides of the shoulder height
    az = np.arctan2(targets[:, 1], targets[:, 0])
    assert np.histogram(az, bins=4, range=(-np.pi, np.pi))[0].min() > 2000
    assert (targets[:, 2] < task.SHOULDER[2]).mean() > 0.02


def test_link_base_distance_matches_dense_sampling():
    rng = np.random.default_rng(2)
    for _ in range(300):
        elbow, tip = task.forward_kinematics(rng.uniform(-3, 3, 3), np)
        s = np.linspace(0, 1, 20001)[:, None]
        points = elbow + s * (tip - elbow)
        excess = points[:, 2] - np.clip(points[:, 2], 0, task.BASE_TOP)
        reference = np.sqrt(points[:, 0] ** 2 + points[:, 1] ** 2 + excess**2).min()
        assert task.link2_base_distance(elbow, tip, np) == pytest.approx(reference, abs=1e-5)


def _mujoco_contacts(model, data, qpos):
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    floor = model.geom("floor").id
    base = model.geom("base").id
    pairs = {(int(c.geom1), int(c.geom2)) for c in data.contact[: data.ncon] if c.dist < 0}
    ground = any(floor in p for p in pairs)
    self_collision = any(base in p for p in pairs)
    return ground, self_collision


def test_collision_flags_agree_with_mujoco_contacts():
    """Away from the 1 mm band where our flag fires early, flags and MuJoCo's contacts agree."""
    model = envs.load_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    seen = {"ground": 0, "self": 0}
    for _ in range(3000):
        q = rng.uniform([-np.pi, -1.9, -2.8], [np.pi, 1.9, 2.8])
        elbow, tip = task.forward_kinematics(q, np)
        ground_gap = min(elbow[2], tip[2]) - task.LINK_RADIUS
        self_gap = task.link2_base_distance(elbow, tip, np) - task.BASE_RADIUS - task.LINK_RADIUS
        ground, self_collision = task.collision_flags(q, np)
        mj_ground, mj_self = _mujoco_contacts(model, data, q)
        if not 0 <= ground_gap < task.COLLISION_TOLERANCE:
            assert bool(ground) == mj_ground == (ground_gap < 0)
        if not 0 <= self_gap < task.COLLISION_TOLERANCE:
            assert bool(self_collision) == mj_self == (self_gap < 0)
        seen["ground"] += mj_ground
        seen["self"] += mj_self
    assert seen["ground"] > 100 and seen["self"] > 10  # both kinds were exercised


def test_start_poses_are_collision_free():
    q = task.start_qpos_from_uniform(np.random.default_rng(4).random((10_000, 3)), np)
    ground, self_collision = task.collision_flags(q, np)
    assert ground.sum() == 0 and self_collision.sum() == 0


def test_reward_rises_as_the_fingertip_approaches():
    distances = np.linspace(0.3, 0.0, 301)
    zero = np.zeros_like(distances)
    r = task.reward(distances, np.zeros((301, 3)), zero, zero, zero, task.SUCCESS_RADIUS, np)
    assert np.all(np.diff(r) > 0)
    # staying after a reach pays more than a first visit, a collision costs
    assert task.reward(np.array(0.001), np.zeros(3), 0.0, 0.0, 1.0, 0.005, np) > task.reward(
        np.array(0.001), np.zeros(3), 0.0, 0.0, 0.0, 0.005, np
    )
    assert task.reward(np.array(0.1), np.zeros(3), 1.0, 0.0, 0.0, 0.005, np) < task.reward(
        np.array(0.1), np.zeros(3), 0.0, 0.0, 0.0, 0.005, np
    )
