"""Elbow-up start poses: task.elbow_up_qpos, task.elbow_up_start_qpos_from_uniform, and the envs'
and the config's ``start_poses="elbow_up"``."""

import math

import jax
import numpy as np
import pytest
from tests.helpers import tiny_config

from envs import Reacher3D, Reacher3DEnv, task
from envs.model import load_model


def test_joint_limits_match_the_mjcf():
    model = load_model()
    np.testing.assert_allclose(model.joint("shoulder").range, [-task.SHOULDER_LIMIT, task.SHOULDER_LIMIT])
    np.testing.assert_allclose(model.joint("elbow").range, [-task.ELBOW_LIMIT, task.ELBOW_LIMIT])


def _targets(n, seed=0):
    return task.target_from_uniform(np.random.default_rng(seed).random((n, 3)), np)


def test_elbow_up_pose_is_exact_where_reachable_and_nearest_where_not():
    targets = _targets(2000)
    q = task.elbow_up_qpos(targets, np)
    assert (q[:, 2] >= 0).all() and (q[:, 1] >= -task.SHOULDER_LIMIT - 1e-12).all()
    miss = np.linalg.norm(task.forward_kinematics(q, np)[1] - targets, axis=-1)
    free = q[:, 1] > -task.SHOULDER_LIMIT + 1e-9
    assert free.mean() > 0.8 and miss[free].max() < 1e-9  # within the limit: the exact solution
    # at the limit, no elbow-up pose anywhere (random search over the whole range) gets closer
    rng = np.random.default_rng(1)
    cand = np.stack([rng.uniform(-math.pi, math.pi, 100_000), rng.uniform(-task.SHOULDER_LIMIT, task.SHOULDER_LIMIT,
                     100_000), rng.uniform(0, task.ELBOW_LIMIT, 100_000)], axis=-1)
    tips = task.forward_kinematics(cand, np)[1]
    for i in np.flatnonzero(~free)[:20]:
        assert miss[i] <= np.linalg.norm(tips - targets[i], axis=-1).min() + 1e-5


def test_elbow_up_pose_falls_short_above_57_degrees_at_the_imu_radius():
    """The failed IMU holds' posture: 60 degrees at 0.135 m is 7.7 mm out of its reach."""
    for elevation, short in ((55.0, 0.0), (60.0, 7.7e-3)):
        el = math.radians(elevation)
        target = np.asarray(task.SHOULDER) + 0.135 * np.array([math.cos(el), 0.0, math.sin(el)])
        q = task.elbow_up_qpos(target, np)
        miss = np.linalg.norm(task.forward_kinematics(q, np)[1] - target)
        assert miss == pytest.approx(short, abs=2e-4)
    assert q[1] == -task.SHOULDER_LIMIT and 1.6 < q[2] < 1.8
    # the target is in the workspace: the mirrored posture (yaw + pi, shoulder -pi - s, elbow -e)
    # of the exact elbow-up solution, whose shoulder lies beyond the limit, reaches it
    link1, link2 = task.LINK1_LENGTH, task.FINGERTIP_OFFSET
    e = math.acos((0.135**2 - link1**2 - link2**2) / (2 * link1 * link2))
    s = -el - math.atan2(link2 * math.sin(e), link1 + link2 * math.cos(e))
    assert s < -task.SHOULDER_LIMIT
    mirrored = np.array([math.pi, -math.pi - s, -e])
    assert abs(mirrored[1]) <= task.SHOULDER_LIMIT and abs(mirrored[2]) <= task.ELBOW_LIMIT
    assert np.linalg.norm(task.forward_kinematics(mirrored, np)[1] - target) < 1e-9


def test_half_the_starts_are_jittered_elbow_up_poses_the_rest_the_fallback():
    n = 4000
    rng = np.random.default_rng(2)
    u, targets = rng.random((n, 3)), _targets(n, 3)
    fallback = task.start_qpos_from_uniform(rng.random((n, 3)), np)
    q = task.elbow_up_start_qpos_from_uniform(u, targets, fallback, np)
    kept = ~np.all(q == fallback, axis=-1)
    assert not kept[u[:, 0] >= task.ELBOW_UP_SHARE].any()  # the other half: the task's poses
    assert 0.4 < kept.mean() <= 0.5
    ground, self_collision = task.collision_flags(q, np)
    assert np.maximum(ground, self_collision).max() == 0
    up = task.elbow_up_qpos(targets[kept], np)
    assert np.abs(q[kept, 1:] - up[:, 1:]).max() <= task.ELBOW_UP_JITTER + 1e-12
    np.testing.assert_array_equal(q[kept, 0], up[:, 0])
    assert (q[kept, 2] >= 0).all() and (q[kept, 1] >= -task.SHOULDER_LIMIT).all()


def test_envs_start_elbow_up_on_their_own_targets():
    keys = jax.random.split(jax.random.PRNGKey(4), 256)
    state = jax.vmap(Reacher3D(start_poses="elbow_up").reset)(keys)
    q, targets = np.asarray(state.data.qpos, np.float64), np.asarray(state.target, np.float64)
    plain = jax.vmap(Reacher3D().reset)(keys)
    np.testing.assert_array_equal(np.asarray(plain.target), np.asarray(state.target))  # same targets as "task"
    near = np.abs(q[:, 1:] - task.elbow_up_qpos(targets, np)[:, 1:]).max(axis=-1) <= task.ELBOW_UP_JITTER + 1e-5
    assert 0.35 < near.mean() < 0.65
    env, classic = Reacher3DEnv(), Reacher3DEnv(start_poses="elbow_up")
    near = []
    for seed in range(100):
        env.reset(seed=seed)
        obs, _ = classic.reset(seed=seed)
        np.testing.assert_array_equal(env.target, classic.target)
        assert obs[15] == 0 and obs[16] == 0
        up = task.elbow_up_qpos(classic.target, np)
        near.append(np.abs(classic.data.qpos[1:] - up[1:]).max() <= task.ELBOW_UP_JITTER + 1e-9)
    assert 0.3 < np.mean(near) < 0.7


def test_config_takes_elbow_up_and_evaluation_keeps_the_tasks():
    from snntd3_jax.training.trainer import make_train

    trainer = make_train(tiny_config(start_poses="elbow_up"))
    assert trainer.env.start_poses == "elbow_up" and trainer.eval_env.start_poses == "task"


def test_evaluate_offers_every_start_pose():
    from snntd3_jax.cli import evaluate

    action = next(a for a in evaluate.build_parser()._actions if a.dest == "start_poses")
    assert tuple(action.choices) == task.START_POSES


def test_trap_starts_are_elbow_up_poses_exactly_where_that_pose_cannot_reach_the_target():
    n = 20000
    rng = np.random.default_rng(5)
    u, targets = rng.random((n, 3)), _targets(n, 6)
    fallback = task.start_qpos_from_uniform(rng.random((n, 3)), np)
    q = task.trap_start_qpos_from_uniform(u, targets, fallback, np)
    kept = ~np.all(q == fallback, axis=-1)
    up = task.elbow_up_qpos(targets, np)
    short = np.linalg.norm(task.forward_kinematics(up, np)[1] - targets, axis=-1) > task.TRAP_SHORT
    np.testing.assert_array_equal(kept, short)  # every unreachable target, and no other, starts trapped
    assert 0.05 < kept.mean() < 0.1  # about 7% of the task's targets
    assert np.abs(q[kept, 1:] - up[kept, 1:]).max() <= task.ELBOW_UP_JITTER + 1e-12
    np.testing.assert_array_equal(q[kept, 0], up[kept, 0])
    assert (q[kept, 2] >= 0).all() and np.all(q[kept, 1] <= -task.SHOULDER_LIMIT + task.ELBOW_UP_JITTER)
    # a trapped start is out of reach of its target by more than the success radius, before the jitter
    assert (np.linalg.norm(task.forward_kinematics(up[kept], np)[1] - targets[kept], axis=-1) > 0.005).all()


def test_both_envs_start_trapped_on_the_same_high_targets():
    keys = jax.random.split(jax.random.PRNGKey(7), 512)
    env = Reacher3D(start_poses="trap", target_elevation="angle")
    state = jax.vmap(env.reset)(keys)
    q, targets = np.asarray(state.data.qpos, np.float64), np.asarray(state.target, np.float64)
    up = task.elbow_up_qpos(targets, np)
    trapped = np.abs(q[:, 1:] - up[:, 1:]).max(axis=-1) <= task.ELBOW_UP_JITTER + 1e-5
    short = np.linalg.norm(task.forward_kinematics(up, np)[1] - targets, axis=-1) > task.TRAP_SHORT
    assert trapped[short].all() and 0.08 < short.mean() < 0.2  # targets uniform in angle: about 13%
    elevation = np.degrees(np.arcsin((targets - np.asarray(task.SHOULDER))[:, 2] / np.linalg.norm(
        targets - np.asarray(task.SHOULDER), axis=-1)))
    assert elevation[short].min() > 35 and np.median(elevation[short]) > 55  # high targets alone
    classic, plain = Reacher3DEnv(start_poses="trap"), Reacher3DEnv()  # the classic env: the task's targets
    starts = 0
    for seed in range(400):
        plain.reset(seed=seed)
        classic.reset(seed=seed)
        np.testing.assert_array_equal(plain.target, classic.target)
        pose = task.elbow_up_qpos(classic.target, np)
        if np.linalg.norm(task.forward_kinematics(pose, np)[1] - classic.target) > task.TRAP_SHORT:
            starts += 1
            assert np.abs(classic.data.qpos[1:] - pose[1:]).max() <= task.ELBOW_UP_JITTER + 1e-9
        else:
            np.testing.assert_array_equal(classic.data.qpos, plain.data.qpos)
    assert 10 < starts < 50  # about 7% of 400
