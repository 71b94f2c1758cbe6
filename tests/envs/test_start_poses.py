"""Wide training start poses: task.wide_start_qpos_from_uniform, Reacher3D's and TrainConfig's
``start_poses``; evaluation keeps the task's start poses."""

import jax
import numpy as np
import pytest
from tests.helpers import tiny_config

from envs import Reacher3D, task


def _both(n, seed=0):
    rng = np.random.default_rng(seed)
    fallback = task.start_qpos_from_uniform(rng.random((n, 3)), np)
    u = rng.random((n, 3))
    return u, fallback, task.wide_start_qpos_from_uniform(u, fallback, np)


def test_wide_poses_are_collision_free_and_reach_the_bent_postures():
    u, fallback, q = _both(20_000)
    ground, self_collision = task.collision_flags(q, np)
    assert ground.max() == 0 and self_collision.max() == 0
    kept = ~np.all(q == fallback, axis=-1)
    assert kept.mean() > 0.6, kept.mean()  # most draws are wide poses, not the fallback
    wide = q[kept]
    assert wide[:, 1].min() < task.WIDE_START_SHOULDER[0] + 0.05 and wide[:, 1].max() > 0.2
    assert np.abs(wide[:, 2]).max() > 2.1  # the task's starts keep |elbow| <= 0.6
    # elbow up against the shoulder's upper limit, the posture the IMU holds got stuck in
    assert ((wide[:, 1] < -1.8) & (wide[:, 2] > 1.5)).sum() > 100


def _raw_wide(u):
    """The wide pose of each sample, before the collision check."""
    lo, hi = np.array([-np.pi, task.WIDE_START_SHOULDER[0], task.WIDE_START_ELBOW[0]]), \
        np.array([np.pi, task.WIDE_START_SHOULDER[1], task.WIDE_START_ELBOW[1]])
    return lo + u * (hi - lo)


def test_where_a_wide_pose_collides_the_task_pose_is_used():
    u, fallback, q = _both(20_000, seed=1)
    collided = np.maximum(*task.collision_flags(_raw_wide(u), np)) == 1
    assert 0 < collided.mean() < 0.4
    np.testing.assert_array_equal(q[collided], fallback[collided])
    np.testing.assert_allclose(q[~collided], _raw_wide(u)[~collided], atol=1e-12)


def test_env_resets_from_wide_poses_only_when_asked():
    keys = jax.random.split(jax.random.PRNGKey(2), 1024)
    task_q = np.asarray(jax.vmap(Reacher3D().reset)(keys).data.qpos)
    wide_state = jax.vmap(Reacher3D(start_poses="wide").reset)(keys)
    wide_q = np.asarray(wide_state.data.qpos)
    assert np.abs(task_q[:, 2]).max() <= task.START_ELBOW[1] + 1e-6
    assert (np.abs(wide_q[:, 2]) > 1.0).mean() > 0.3
    # at rest and free of collisions: the observation's two collision flags are off
    obs = np.asarray(wide_state.obs)
    assert obs[:, 15:17].max() == 0 and np.asarray(wide_state.data.qvel).max() == 0
    # the same targets: only the pose draw differs
    np.testing.assert_array_equal(np.asarray(wide_state.target), np.asarray(jax.vmap(Reacher3D().reset)(keys).target))


def test_bad_start_poses_are_refused_and_evaluation_keeps_the_tasks():
    from snntd3_jax import config
    from snntd3_jax.training.trainer import make_train

    assert config.START_POSES == task.START_POSES and config.TARGET_ELEVATIONS == task.TARGET_ELEVATIONS

    with pytest.raises(ValueError, match="start_poses"):
        Reacher3D(start_poses="everywhere")
    with pytest.raises(ValueError, match="start_poses"):
        tiny_config(start_poses="everywhere")
    trainer = make_train(tiny_config(start_poses="wide"))
    assert trainer.env.start_poses == "wide" and trainer.eval_env.start_poses == "task"


def test_classic_env_draws_wide_poses_with_the_same_targets():
    from envs import Reacher3DEnv

    plain, wide = Reacher3DEnv(), Reacher3DEnv(start_poses="wide")
    elbows = []
    for seed in range(200):
        plain.reset(seed=seed)
        obs, _ = wide.reset(seed=seed)
        np.testing.assert_array_equal(plain.target, wide.target)
        assert obs[15] == 0 and obs[16] == 0  # no collision flag at the start
        elbows.append(wide.data.qpos[2])
    assert np.abs(elbows).max() > 1.5 > task.START_ELBOW[1]
    with pytest.raises(ValueError, match="start_poses"):
        Reacher3DEnv(start_poses="everywhere")
