"""The classic-MuJoCo twin behind the gymnasium API."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401  (registers Reacher3D-v0)
from envs import task


def test_passes_gymnasium_env_checker():
    env = gym.make("Reacher3D-v0", render_mode="rgb_array")
    check_env(env.unwrapped)
    env.close()


def test_render_rgb_array():
    env = gym.make("Reacher3D-v0", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


def test_bad_actions_are_clear_errors():
    env = gym.make("Reacher3D-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0]))


def test_target_can_move_during_an_episode():
    env = gym.make("Reacher3D-v0").unwrapped
    env.reset(seed=1)
    obs = env.reset_to([0.3, -0.6, 0.4], np.zeros(3), [0.1, 0.0, 0.15])
    env.set_target([0.0, 0.12, 0.1])
    moved, *_ = env.step(np.zeros(3))
    expected = (np.array([0.0, 0.12, 0.1]) - np.asarray(task.SHOULDER)) / task.REACH
    np.testing.assert_allclose(moved[9:12], expected, atol=1e-6)
    assert not np.allclose(obs[9:12], moved[9:12])
    with pytest.raises(ValueError):
        env.set_target([0.0, np.inf, 0.1])


def test_episode_truncates_at_the_time_limit():
    env = gym.make("Reacher3D-v0", episode_length=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(3))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def _task_outputs(qpos, qvel, target, action, xp):
    elbow, tip = task.forward_kinematics(qpos, xp)
    ground, self_collision = task.collision_flags(qpos, xp)
    gap = task.link2_base_distance(elbow, tip, xp)
    distance = np.float64(np.sqrt(np.sum((target - tip) ** 2)))
    within = np.float64(distance < task.SUCCESS_RADIUS)
    obs = task.observation(qpos, qvel, target, tip, ground, self_collision, within, xp)
    rew = task.reward(distance, action, ground, self_collision, 1.0, task.SUCCESS_RADIUS, xp)
    return [np.asarray(x, np.float64) for x in (elbow, tip, gap, ground, self_collision, obs, rew)]


def test_scalar_numpy_matches_numpy_bit_for_bit():
    """The fast namespace of the classic env computes the task's very values, flags included."""
    from envs.classic import SCALAR_NUMPY

    rng = np.random.default_rng(3)
    poses = list(rng.uniform(-3.2, 3.2, (3000, 3)))
    poses += [np.array([0.4, -0.3, 0.3]), np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.2, 2.5])]  # link 2 flat; at rest
    flags = np.zeros(2)
    for qpos in poses:
        qvel, target, action = rng.normal(size=3), task.target_from_uniform(rng.random(3), np), rng.uniform(-1, 1, 3)
        fast = _task_outputs(qpos, qvel, target, action, SCALAR_NUMPY)
        ref = _task_outputs(qpos, qvel, target, action, np)
        for a, b in zip(fast, ref):
            assert a.shape == b.shape and np.array_equal(a, b)
        flags += fast[3:5]
    assert flags.min() > 0, "the poses should include ground and self collisions"


def test_step_is_the_task_code_on_numpy():
    """Observation and reward of a step equal envs.task evaluated with plain numpy on the new state."""
    env = gym.make("Reacher3D-v0").unwrapped
    env.reset(seed=5)
    rng = np.random.default_rng(5)
    reached = False
    for _ in range(60):
        action = rng.uniform(-1.5, 1.5, 3)
        obs, reward, *_ = env.step(action)
        qpos, qvel, target = env.data.qpos.copy(), env.data.qvel.copy(), env.target
        _, tip = task.forward_kinematics(qpos, np)
        ground, self_collision = task.collision_flags(qpos, np)
        distance = np.linalg.norm(target - tip)
        within = np.asarray(float(distance < env.success_radius))
        expected = task.observation(qpos, qvel, target, tip, ground, self_collision, within, np).astype(np.float32)
        clipped = np.clip(action, -1.0, 1.0)
        expected_reward = task.reward(distance, clipped, ground, self_collision, float(reached), env.success_radius, np)
        assert np.array_equal(obs, expected) and reward == float(expected_reward)
        reached = reached or bool(within)
