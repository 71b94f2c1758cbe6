"""Training targets drawn uniformly in elevation angle: task.target_from_uniform's ``elevation``,
Reacher3D's and TrainConfig's ``target_elevation``; evaluation keeps the task's distribution."""

import math

import jax
import numpy as np
import pytest
from tests.helpers import tiny_config

from envs import Reacher3D, task

HIGH = math.radians(55.0)


def _elevation(targets):
    offset = np.asarray(targets, float) - np.asarray(task.SHOULDER)
    return np.arcsin(offset[..., 2] / np.linalg.norm(offset, axis=-1)), np.linalg.norm(offset, axis=-1)


def _expected_high_share(elevation, n=400_000):
    """Share of targets above 55 degrees, from the sampling's definition (numpy, many samples)."""
    u = np.random.default_rng(11).uniform(size=(n, 3))
    return float((_elevation(task.target_from_uniform(u, np, elevation))[0] > HIGH).mean())


def test_angle_sampling_is_uniform_in_angle_and_stays_in_the_shell():
    u = np.random.default_rng(0).uniform(size=(50_000, 3))
    el_angle, r_angle = _elevation(task.target_from_uniform(u, np, "angle"))
    el_volume, r_volume = _elevation(task.target_from_uniform(u, np, "volume"))
    # the radius and azimuth are drawn the same way; only the elevation differs
    np.testing.assert_allclose(r_angle, r_volume, rtol=1e-12)
    low = np.arcsin(np.maximum((task.TARGET_MIN_HEIGHT - task.SHOULDER[2]) / r_angle, -1.0))
    # angle: the elevation is an affine map of the uniform sample; volume: its sine is
    np.testing.assert_allclose(el_angle, low + u[:, 1] * (task.TARGET_MAX_ELEVATION - low), atol=1e-9)
    np.testing.assert_allclose(np.sin(el_volume), np.sin(low) + u[:, 1] * (math.sin(task.TARGET_MAX_ELEVATION) - np.sin(low)),
                               atol=1e-9)
    targets = task.target_from_uniform(u, np, "angle")
    assert targets[:, 2].min() >= task.TARGET_MIN_HEIGHT - 1e-9
    assert el_angle.max() <= task.TARGET_MAX_ELEVATION + 1e-9
    # the top of the shell gets a clearly larger share
    high_angle, high_volume = (el_angle > HIGH).mean(), (el_volume > HIGH).mean()
    assert 1.4 < high_angle / high_volume < 2.2, (high_angle, high_volume)


def _trap_share(targets):
    """Share of ``targets`` that the elbow-up pose nearest each leaves more than TRAP_SHORT short
    (the episodes that start_poses="trap" starts near that pose)."""
    pose = task.elbow_up_qpos(targets, np)
    return float((np.linalg.norm(task.forward_kinematics(pose, np)[1] - targets, axis=-1) > task.TRAP_SHORT).mean())


def test_top_sampling_draws_half_as_angle_and_half_in_the_top_band():
    u = np.random.default_rng(1).uniform(size=(100_000, 3))
    el_top, r_top = _elevation(task.target_from_uniform(u, np, "top"))
    lower = u[:, 1] < 0.5
    # the lower half of the elevation sample is "angle" of twice that sample; the upper half the band
    doubled = u.copy()
    doubled[:, 1] = 2.0 * u[:, 1]
    el_angle, r_angle = _elevation(task.target_from_uniform(doubled, np, "angle"))
    np.testing.assert_allclose(el_top[lower], el_angle[lower], atol=1e-9)
    np.testing.assert_allclose(r_top, r_angle, rtol=1e-12)
    band = el_top[~lower]
    np.testing.assert_allclose(band, task.TOP_ELEVATION + (2.0 * u[~lower, 1] - 1.0) * (task.TARGET_MAX_ELEVATION - task.TOP_ELEVATION),
                               atol=1e-9)
    assert el_top.max() <= task.TARGET_MAX_ELEVATION + 1e-9
    assert task.target_from_uniform(u, np, "top")[:, 2].min() >= task.TARGET_MIN_HEIGHT - 1e-9
    # what it is for: about twice the trap targets of "angle", which has about twice the task's
    shares = {e: _trap_share(task.target_from_uniform(u, np, e)) for e in ("volume", "angle", "top")}
    assert 0.05 < shares["volume"] < 0.09 and 1.6 < shares["angle"] / shares["volume"] < 2.0, shares
    assert 1.8 < shares["top"] / shares["angle"] < 2.4, shares


def test_env_resets_follow_the_chosen_sampling():
    keys = jax.random.split(jax.random.PRNGKey(5), 4096)
    shares = {}
    for elevation in ("volume", "angle", "top"):
        env = Reacher3D(target_elevation=elevation)
        targets = np.asarray(jax.vmap(env.reset)(keys).target)
        shares[elevation] = float((_elevation(targets)[0] > HIGH).mean())
        # 4096 draws: the share is within 4 standard errors of the definition's
        expected = _expected_high_share(elevation)
        assert abs(shares[elevation] - expected) < 4 * math.sqrt(expected * (1 - expected) / len(keys)), (elevation, shares)
    assert shares["top"] > 1.3 * shares["angle"] > 1.3 * 1.3 * shares["volume"]


def test_bad_target_elevation_is_refused_everywhere():
    with pytest.raises(ValueError, match="elevation"):
        task.target_from_uniform(np.zeros((1, 3)), np, "sine")
    with pytest.raises(ValueError, match="target_elevation"):
        Reacher3D(target_elevation="sine")
    with pytest.raises(ValueError, match="target_elevation"):
        tiny_config(target_elevation="sine")


def test_trainer_trains_on_angle_targets_and_evaluates_on_the_tasks():
    from snntd3_jax.training.trainer import make_train

    trainer = make_train(tiny_config(target_elevation="angle"))
    assert trainer.env.target_elevation == "angle"
    assert trainer.eval_env is not trainer.env and trainer.eval_env.target_elevation == "volume"
    plain = make_train(tiny_config())
    assert plain.eval_env is plain.env and plain.env.target_elevation == "volume"


def test_cli_option():
    from snntd3_jax.cli import train

    for elevation in ("angle", "top"):
        args = train.build_parser().parse_args(["--target-elevation", elevation])
        assert train.config_from_args(args).env.target_elevation == elevation
    with pytest.raises(SystemExit):
        train.build_parser().parse_args(["--target-elevation", "sine"])
