"""The MJX environment: shapes, stability, recompilation, flags, bad input, and MJX vs classic."""

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import task

FREE_POSE = np.array([0.3, -0.6, 0.4])


def test_reset_and_step_shapes_dtypes(mjx_env):
    state = jax.jit(mjx_env.reset)(jax.random.PRNGKey(0))
    assert mjx_env.observation_size == 18 and mjx_env.action_size == 3
    assert state.obs.shape == (18,) and state.obs.dtype == jnp.float32
    assert state.target.shape == (3,) and state.steps.dtype == jnp.int32
    step = jax.jit(mjx_env.step)
    state = step(state, jnp.zeros(3))
    assert state.reward.shape == () and state.reward.dtype == jnp.float32
    assert state.done.dtype == jnp.bool_ and state.truncated.dtype == jnp.bool_
    state = step(state, jnp.ones(3) * 0.5)
    assert step._cache_size() == 1, "the second call of the jitted step recompiled"


def test_random_actions_over_several_episodes_no_nan_and_auto_reset():
    env = envs.Reacher3D(episode_length=40)
    n, steps = 8, 130
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), n))  # eager resets mix committed and uncommitted arrays, a cache miss
    first_target = np.asarray(state.target)

    def body(state, key):
        action = jax.random.uniform(key, (n, 3), minval=-1, maxval=1)
        state = jax.vmap(env.step)(state, action)
        return state, (state.obs, state.final_obs, state.reward, state.episode_done, state.truncated, state.steps)

    rollout = jax.jit(lambda s, k: jax.lax.scan(body, s, jax.random.split(k, steps)))
    state, (obs, final_obs, reward, done, truncated, counters) = rollout(state, jax.random.PRNGKey(2))
    state, _ = rollout(state, jax.random.PRNGKey(3))
    assert rollout._cache_size() == 1
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    done = np.asarray(done)
    assert done[39].all() and done[79].all() and done[119].all() and done.sum() == 3 * n
    assert np.asarray(truncated).sum() == 3 * n
    assert np.all(np.asarray(counters)[39] == 0) and np.all(np.asarray(counters)[40] == 1)
    # bootstrapping: the pre-reset observation is kept, the new episode starts elsewhere
    assert not np.allclose(obs[39], final_obs[39])
    assert np.allclose(obs[38], final_obs[38])
    assert not np.allclose(np.asarray(state.target), first_target)


def test_automatic_reset_of_input_fields_only_changes_nothing():
    """The automatic reset selects only mjx.Data's input fields; over episodes with resets and
    floor contacts it must give exactly what a select over all of mjx.Data gives."""

    def rollout(fields="inputs"):
        env = envs.Reacher3D(episode_length=9, reset_fields=fields)
        state = jax.vmap(lambda q, t: env.reset_to(q, jnp.zeros(3), t))(
            jnp.array([[0.3, -1.2, 2.0], [0.0, 0.4, 0.3]]), jnp.array([[0.1, 0.05, 0.12], [0.12, 0.0, 0.1]]))
        actions = jax.random.uniform(jax.random.PRNGKey(4), (30, 2, 3), minval=-1, maxval=1)

        def body(state, action):
            state = jax.vmap(env.step)(state, action)
            return state, (state.obs, state.episode_done)

        return jax.jit(lambda s: jax.lax.scan(body, s, actions))(state)

    final, (obs, done) = rollout()
    assert np.asarray(done).sum() == 6  # three resets per env
    final_ref, (obs_ref, _) = rollout("all")
    np.testing.assert_array_equal(obs, obs_ref)
    np.testing.assert_array_equal(final.data.qpos, final_ref.data.qpos)
    np.testing.assert_array_equal(final.data.qvel, final_ref.data.qvel)


def _rollout(env, state, actions):
    step = jax.jit(env.step)
    out = []
    for a in actions:
        state = step(state, jnp.asarray(a, jnp.float32))
        out.append(state)
    return out


@pytest.mark.slow  # compiles a rollout of its own (30 s on two cores)
def test_ground_flag_fires_when_driven_into_the_floor(mjx_env):
    state = mjx_env.reset_to([0.0, 0.0, 0.0], np.zeros(3), [0.1, 0.0, 0.15])
    states = _rollout(mjx_env, state, [[0.0, 1.0, 0.0]] * 100)  # shoulder pitched down at full torque
    ground = np.array([float(s.obs[15]) for s in states])
    assert ground[-1] == 1.0 and ground[0] == 0.0
    tip_z = min(float(task.forward_kinematics(s.data.qpos, jnp)[1][2]) for s in states)
    assert tip_z > task.LINK_RADIUS - 0.005, "the floor contact held the fingertip up"
    assert int(states[-1].metrics.ground_steps) == int(ground.sum())


@pytest.mark.slow  # compiles the env with the sensor (33 s on two cores)
def test_touch_sensor_only_when_asked_for(mjx_env):
    pressed = [[0.0, 1.0, 0.0]] * 60  # fingertip pushed into the floor
    with_sensor = envs.Reacher3D(sensors=True)
    touch = _rollout(with_sensor, with_sensor.reset_to([0.0, 0.0, 0.0], np.zeros(3), [0.1, 0.0, 0.15]), pressed)
    skipped = _rollout(mjx_env, mjx_env.reset_to([0.0, 0.0, 0.0], np.zeros(3), [0.1, 0.0, 0.15]), pressed)
    assert float(touch[-1].data.sensordata[0]) > 0.01  # newtons on the fingertip site
    assert float(touch[0].data.sensordata[0]) == 0.0
    assert all(float(s.data.sensordata[0]) == 0.0 for s in skipped)
    np.testing.assert_array_equal(np.asarray(touch[-1].obs), np.asarray(skipped[-1].obs))  # nothing else changes


def test_self_flag_fires_in_a_self_colliding_pose(mjx_env):
    # upper arm raised 50 degrees, elbow folded fully: link 2 comes back onto the base column
    pose = np.array([0.0, -0.9, 2.8])
    elbow, tip = task.forward_kinematics(pose, np)
    assert task.link2_base_distance(elbow, tip, np) < task.BASE_RADIUS + task.LINK_RADIUS
    state = mjx_env.reset_to(pose, np.zeros(3), [0.1, 0.0, 0.15])
    assert float(state.obs[16]) == 1.0 and float(state.obs[15]) == 0.0
    free = mjx_env.reset_to(FREE_POSE, np.zeros(3), [0.1, 0.0, 0.15])
    assert float(free.obs[15]) == 0.0 and float(free.obs[16]) == 0.0


def test_reached_flag_switches_at_five_millimetres(mjx_env):
    _, tip = task.forward_kinematics(FREE_POSE, np)
    direction = np.array([0.0, 0.6, 0.8])
    near = mjx_env.reset_to(FREE_POSE, np.zeros(3), tip + 0.0049 * direction)
    far = mjx_env.reset_to(FREE_POSE, np.zeros(3), tip + 0.0051 * direction)
    assert float(near.obs[17]) == 1.0 and float(far.obs[17]) == 0.0


def test_bad_actions_under_jit(mjx_env):
    state = mjx_env.reset_to(FREE_POSE, np.zeros(3), [0.1, 0.0, 0.15])
    step = jax.jit(mjx_env.step)
    nan_step = step(state, jnp.array([jnp.nan, 0.0, 0.0]))
    zero_step = step(state, jnp.zeros(3))
    assert int(nan_step.metrics.bad_action_steps) == 1 and int(zero_step.metrics.bad_action_steps) == 0
    np.testing.assert_allclose(nan_step.obs, zero_step.obs)  # the NaN entry became zero torque
    big = step(state, jnp.array([5.0, -7.0, 0.5]))
    clipped = step(state, jnp.array([1.0, -1.0, 0.5]))
    np.testing.assert_allclose(big.obs, clipped.obs)
    with pytest.raises(ValueError, match="shape"):
        mjx_env.step(state, jnp.zeros(4))


def test_mjx_and_classic_agree_under_the_same_actions(mjx_env):
    classic = gym.make("Reacher3D-v0")
    classic.reset(seed=0)
    target = np.array([0.1, 0.05, 0.15])
    actions = np.random.default_rng(0).uniform(-1, 1, (100, 3))
    obs_c = [classic.unwrapped.reset_to(FREE_POSE, np.zeros(3), target)]
    rew_c = []
    for a in actions:
        o, r, *_ = classic.step(a)
        obs_c.append(o)
        rew_c.append(r)
    states = _rollout(mjx_env, mjx_env.reset_to(FREE_POSE, np.zeros(3), target), actions)
    obs_m = [np.asarray(mjx_env.reset_to(FREE_POSE, np.zeros(3), target).obs)] + [np.asarray(s.obs) for s in states]
    rew_m = [float(s.reward) for s in states]
    np.testing.assert_allclose(np.array(obs_m), np.array(obs_c), atol=1e-4)
    np.testing.assert_allclose(rew_m, rew_c, atol=1e-4)
    assert sum(o[15] for o in obs_c) > 0, "the sequence should include floor contacts"


def test_missing_and_broken_mjcf_give_one_line_errors(tmp_path):
    with pytest.raises(envs.ModelLoadError) as missing:
        envs.Reacher3D(xml_path=tmp_path / "nope.xml")
    assert "nope.xml" in str(missing.value) and "\n" not in str(missing.value)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(envs.ModelLoadError) as bad:
        envs.Reacher3DEnv(xml_path=broken)
    assert "broken.xml" in str(bad.value) and "\n" not in str(bad.value)
