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
