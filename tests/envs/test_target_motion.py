"""Targets that move within an episode: envs.reacher3d's target_motion and TrainConfig's."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tests.helpers import tiny_config

from envs import Reacher3D, task
from envs.reacher3d import minimum_jerk

STEPS = 120


def _targets(env, seed=0, steps=STEPS):
    """Targets, mocap positions, episode steps and motion states of a rollout under random actions."""

    @jax.jit
    def rollout(key):
        k_reset, k_act = jax.random.split(key)
        state = env.reset(k_reset)

        def body(state, k):
            state = env.step(state, jax.random.uniform(k, (3,), minval=-1.0, maxval=1.0))
            return state, (state.target, state.data.mocap_pos[0], state.steps, state.motion, state.obs)

        return jax.lax.scan(body, state, jax.random.split(k_act, steps))

    state, out = rollout(jax.random.PRNGKey(seed))
    assert rollout._cache_size() == 1
    return state, jax.tree.map(np.asarray, out)


def _in_shell(targets):
    offset = targets - np.asarray(task.SHOULDER)
    r = np.linalg.norm(offset, axis=-1)
    eps = 1e-5
    return ((r >= task.TARGET_R_MIN - eps) & (r <= task.TARGET_R_MAX + eps)
            & (targets[..., 2] >= task.TARGET_MIN_HEIGHT - eps)).all()


def test_fixed_is_todays_env(mjx_env):
    env = Reacher3D(target_motion="fixed")
    key = jax.random.PRNGKey(3)
    a, b = jax.jit(env.reset)(key), jax.jit(mjx_env.reset)(key)
    step_a, step_b = jax.jit(env.step), jax.jit(mjx_env.step)
    targets = []
    for k in jax.random.split(jax.random.PRNGKey(4), 5):
        action = jax.random.uniform(k, (3,), minval=-1.0, maxval=1.0)
        a, b = step_a(a, action), step_b(b, action)
        np.testing.assert_array_equal(np.asarray(a.obs), np.asarray(b.obs))
        np.testing.assert_array_equal(np.asarray(a.key), np.asarray(b.key))
        targets.append(np.asarray(a.target))
    assert all((t == targets[0]).all() for t in targets)


def test_fixed_target_is_constant_within_an_episode():
    env = Reacher3D(episode_length=50, target_motion="fixed")
    _, (targets, mocap, steps, _, _) = _targets(env)
    first_episode = targets[:49]  # steps 1..49 of the first episode
    assert (first_episode == first_episode[0]).all()
    np.testing.assert_array_equal(mocap, targets)


@pytest.mark.slow  # a rollout of jumps (18 s on two cores)
def test_jumps_change_the_target_inside_the_shell():
    env = Reacher3D(episode_length=STEPS + 10, target_motion="jumps", dwell_steps=(20, 40))
    reset_target = np.asarray(jax.jit(env.reset)(jax.random.PRNGKey(0)).target)
    _, (targets, mocap, steps, _, obs) = _targets(env)
    assert (steps == np.arange(1, STEPS + 1)).all()  # one episode, no reset
    moves = np.any(targets[1:] != targets[:-1], axis=-1)
    assert moves.sum() >= 2  # holds of 20-40 steps in 120
    assert np.any(targets[0] != reset_target) or moves.any()
    jumps = np.linalg.norm(targets[1:] - targets[:-1], axis=-1)[moves]
    assert jumps.min() > 1e-4  # a jump, not a drift
    gaps = np.diff(np.flatnonzero(moves))
    assert gaps.min() >= 20 and gaps.max() <= 40
    assert _in_shell(targets) and _in_shell(reset_target)
    np.testing.assert_allclose(mocap, targets, atol=0)
    # The observation carries the current target (relative to the shoulder, in reaches).
    np.testing.assert_allclose(obs[:, 9:12], (targets - np.asarray(task.SHOULDER)) / task.REACH, atol=1e-6)


def test_glides_move_smoothly_to_the_drawn_goal():
    env = Reacher3D(episode_length=400, target_motion="glides", dwell_steps=(10, 20), glide_steps=(30, 40))
    _, (targets, mocap, steps, motion, _) = _targets(env, seed=1, steps=300)
    np.testing.assert_allclose(mocap, targets, atol=0)
    assert _in_shell(motion.goal)
    step = np.linalg.norm(np.diff(targets, axis=0), axis=-1)
    # The fastest minimum-jerk speed is 1.875 / duration of the distance; shell diameter 0.38 m.
    assert step.max() <= 1.875 * 2 * task.TARGET_R_MAX / 30 + 1e-6
    gliding = motion.glide_steps > 0
    starts = np.flatnonzero(gliding[1:] & ~gliding[:-1]) + 1
    ends = np.flatnonzero(~gliding[1:] & gliding[:-1]) + 1  # first step of the hold after a glide
    assert len(starts) >= 2 and len(ends) >= 2
    for e in ends[ends < len(targets) - 1]:
        # the glide's last step (output e) lands on the goal that was drawn for it, then holds
        np.testing.assert_array_equal(targets[e], motion.goal[e - 1])
        assert np.all(targets[e + 1] == targets[e])
    for s in starts[starts + 40 < len(targets)]:
        np.testing.assert_array_equal(motion.start[s], targets[s - 1])  # starts where the target was
        distance = np.linalg.norm(motion.goal[s] - motion.start[s])
        duration = int(motion.glide_steps[s])
        peak = step[s - 1 : s + duration - 1].max()
        np.testing.assert_allclose(peak, 1.875 * distance / duration, rtol=0.05)
        # zero velocity at both ends (s'(0) = s'(1) = 0): the first and the last step of a glide
        # cover s(1/D) ~ 10/D^3 of the distance, against ~1.875/D at the peak (a linear path: 1/D)
        edge = float(minimum_jerk(jnp.float32(1.0 / duration))) * distance
        for first_or_last in (step[s - 1], step[s + duration - 2]):
            np.testing.assert_allclose(first_or_last, edge, rtol=2e-3, atol=1e-8)
            assert first_or_last <= 6.0 / duration**2 * peak


def test_minimum_jerk_has_zero_velocity_and_acceleration_at_the_ends():
    s = lambda t: minimum_jerk(t)  # noqa: E731
    v, a = jax.grad(s), jax.grad(jax.grad(s))
    for tau in (0.0, 1.0):
        assert abs(float(v(jnp.float32(tau)))) < 1e-6 and abs(float(a(jnp.float32(tau)))) < 1e-5
    assert float(s(jnp.float32(0.0))) == 0.0 and float(s(jnp.float32(1.0))) == 1.0
    assert abs(float(v(jnp.float32(0.5))) - 1.875) < 1e-5


def test_moving_targets_reset_and_vmap():
    env = Reacher3D(episode_length=30, target_motion="glides", dwell_steps=(5, 10), glide_steps=(10, 15))
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(5), 3))
    step = jax.jit(jax.vmap(env.step))
    for _ in range(31):
        state = step(state, jnp.zeros((3, 3)))
    assert step._cache_size() == 1
    assert bool(state.episode_done.any()) is False and int(state.steps[0]) == 1  # reset at step 30
    np.testing.assert_array_equal(np.asarray(state.data.mocap_pos[:, 0]), np.asarray(state.target))
    explicit = env.reset_to(np.zeros(3), np.zeros(3), np.array([0.1, 0.05, 0.15]))
    assert int(explicit.motion.hold_left) >= 5 and _in_shell(np.asarray(explicit.motion.goal))


def test_bad_target_motion_options():
    with pytest.raises(ValueError, match="target_motion"):
        Reacher3D(target_motion="spiral")
    with pytest.raises(ValueError, match="glide_steps"):
        Reacher3D(target_motion="glides", glide_steps=(5, 2))
    with pytest.raises(ValueError, match="target_motion"):
        tiny_config(target_motion="spiral")


@pytest.mark.slow  # compiles a trainer (21 s on two cores)
def test_trainer_with_gliding_targets_runs_a_chunk_and_evaluates_on_fixed_ones():
    from snntd3_jax.training.trainer import make_train

    config = tiny_config(target_motion="glides")
    trainer = make_train(config)
    assert trainer.env.target_motion == "glides" and trainer.eval_env.target_motion == "fixed"
    hp = config.hyperparams()
    state = trainer.init(jax.random.PRNGKey(0), hp)
    state, metrics = jax.jit(trainer.chunk)(state, hp)
    assert bool(metrics.finite)
    assert int(state.env_steps) == config.env.num_envs * config.program.iters_per_chunk
