"""envs.brax: Reacher3D behind Brax's Env interface, and Brax's PPO and SAC trained through it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from envs import Reacher3D
from envs.brax import METRICS, BraxReacher3D, _device_put_replicated, wrap_for_training
from snntd3_jax.policy.evaluation import evaluate_mjx

from brax.envs.wrappers import training as brax_wrappers  # noqa: E402  (after envs.brax's shim)
from brax.training import acting


def _rollout_both(episode_length: int, n: int, steps: int, seed: int = 0):
    """The wrapped Brax env and vmapped Reacher3D from the same keys under the same random actions."""
    brax_env = wrap_for_training(BraxReacher3D(episode_length=episode_length), episode_length)
    ours = Reacher3D(episode_length=episode_length)
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    actions = jax.random.uniform(jax.random.PRNGKey(seed + 1), (steps, n, 3), minval=-1.0, maxval=1.0)

    @jax.jit
    def run(keys, actions):
        def body(carry, action):
            b, o = carry
            b, o = brax_env.step(b, action), jax.vmap(ours.step)(o, action)
            out = dict(b_obs=b.obs, b_reward=b.reward, b_done=b.done, b_trunc=b.info["truncation"], b_steps=b.info["steps"],
                       o_obs=o.obs, o_reward=o.reward, o_done=o.done | o.truncated, o_trunc=o.truncated,
                       target=b.pipeline_state.target, metrics=b.metrics, last=o.last_episode, ended=o.episode_done)
            return (b, o), out

        start = (brax_env.reset(keys), jax.vmap(ours.reset)(keys))
        return jax.lax.scan(body, start, actions)[1]

    return jax.device_get(run(keys, actions))


def test_wrapped_env_equals_reacher3d_and_draws_fresh_targets():
    length, n = 20, 3
    out = _rollout_both(length, n, steps=2 * length + 5)
    np.testing.assert_array_equal(out["b_obs"], out["o_obs"])
    np.testing.assert_array_equal(out["b_reward"], out["o_reward"])
    # episode ends and truncations where Reacher3D has them, Brax's step count restarting with them
    np.testing.assert_array_equal(out["b_done"].astype(bool), out["o_done"])
    np.testing.assert_array_equal(out["b_trunc"].astype(bool), out["o_trunc"])
    assert out["b_done"][length - 1].all() and out["b_done"][2 * length - 1].all()
    assert out["b_done"].sum() == 2 * n
    np.testing.assert_array_equal(out["b_steps"][length], np.ones(n))
    # every episode of a slot has its own target (AutoResetWrapper would have replayed the first)
    first, second, third = out["target"][0], out["target"][length], out["target"][2 * length]
    assert np.all(np.linalg.norm(first - second, axis=-1) > 1e-3)
    assert np.all(np.linalg.norm(second - third, axis=-1) > 1e-3)
    # the per-step metrics sum, per episode, to the episode's own figures
    ended = out["ended"]
    for name, field in (("reached", "reached"), ("held", "held"), ("final_distance", "distance")):
        np.testing.assert_allclose(out["metrics"][name][ended], np.asarray(getattr(out["last"], field), np.float32)[ended])
        assert np.all(out["metrics"][name][~ended] == 0)


def test_brax_default_wrapping_is_refused():
    env = BraxReacher3D(episode_length=10)
    wrapped = brax_wrappers.wrap(env, episode_length=10)
    state = wrapped.reset(jax.random.split(jax.random.PRNGKey(0), 2))
    with pytest.raises(ValueError, match="wrap_for_training"):
        wrapped.step(state, jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match="episode_length"):
        wrap_for_training(env, episode_length=11)
    with pytest.raises(ValueError, match="action_repeat"):
        wrap_for_training(env, episode_length=10, action_repeat=2)


@pytest.mark.slow  # compiles Brax's evaluator and ours over the MJX env (about 30 s on 2 cores)
def test_brax_evaluator_reports_our_rates():
    """Brax's Evaluator on the adapter gives the rates and distances of snntd3_jax.policy.evaluation."""
    length, n, radius = 60, 16, 0.2
    env = BraxReacher3D(episode_length=length, success_radius=radius)
    gain = jnp.array([[0.0, 0.0, 0.0]] * 12 + [[2.0, 0.3, 0.1], [0.2, 2.0, 0.1], [0.1, 0.3, 2.0]] + [[0.0] * 3] * 3)

    def policy(obs):  # a fixed linear policy on the fingertip-to-target vector
        return jnp.tanh(obs @ gain)

    key = jax.random.PRNGKey(7)
    evaluator = acting.Evaluator(
        wrap_for_training(env, length), lambda params: lambda obs, key: (policy(obs), {}),
        num_eval_envs=n, episode_length=length, action_repeat=1, key=key,
    )
    metrics = evaluator.run_evaluation(None, training_metrics={})
    # the Evaluator resets its episodes from the second half of split(key); so does this
    ours = evaluate_mjx(Reacher3D(episode_length=length, success_radius=radius), policy, jax.random.split(key)[1], n)
    reached, held = np.asarray(ours.reached, float), np.asarray(ours.held, float)
    assert 0 < reached.mean() < 1 and 0 < held.mean() < 1, "the check needs a mix of successes and failures"
    assert metrics["eval/episode_reached"] == pytest.approx(reached.mean())
    assert metrics["eval/episode_held"] == pytest.approx(held.mean())
    assert metrics["eval/episode_final_distance"] == pytest.approx(float(np.mean(ours.final_distance)), rel=1e-5)
    assert metrics["eval/avg_episode_length"] == length
    assert set(f"eval/episode_{name}" for name in METRICS) <= set(metrics)


def test_device_put_replicated_shim():
    tree = {"a": jnp.arange(3.0), "b": jnp.float32(2.0)}
    out = _device_put_replicated(tree, jax.local_devices()[:1])
    assert out["a"].shape == (1, 3) and out["b"].shape == (1,)
    np.testing.assert_array_equal(out["a"][0], tree["a"])
    assert hasattr(jax, "device_put_replicated")  # defined on import where jax lacks it


def _check_training(make_policy, params, progress, obs_size=18):
    assert progress, "progress_fn was never called"
    last = progress[-1][1]
    for name in METRICS:
        assert np.isfinite(last[f"eval/episode_{name}"])
    policy = make_policy(params, deterministic=True)
    action, _ = policy(jnp.zeros((4, obs_size)), jax.random.PRNGKey(0))
    assert action.shape == (4, 3) and np.all(np.isfinite(np.asarray(action)))


@pytest.mark.slow
def test_brax_ppo_trains_and_evaluates_through_the_adapter():
    from brax.training.agents.ppo import train as ppo

    env = BraxReacher3D(episode_length=25)
    progress, seen = [], []
    make_policy, params, _ = ppo.train(
        env, num_timesteps=480, episode_length=25, wrap_env_fn=wrap_for_training, num_envs=4, batch_size=4,
        unroll_length=5, num_minibatches=4, num_updates_per_batch=2, num_evals=1, num_eval_envs=4,
        normalize_observations=True, reward_scaling=10.0, discounting=0.995, learning_rate=1e-3, seed=0,
        progress_fn=lambda step, metrics: progress.append((step, metrics)),
        policy_params_fn=lambda step, make, params: seen.append(step),
    )
    _check_training(make_policy, params, progress)
    assert seen[0] == 0 and seen[-1] >= 480


@pytest.mark.slow
def test_brax_sac_trains_and_evaluates_through_the_adapter():
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    env = BraxReacher3D(episode_length=25)
    progress = []
    make_policy, params, _ = sac.train(
        env, num_timesteps=400, episode_length=25, wrap_env_fn=wrap_for_training, num_envs=4, batch_size=16,
        grad_updates_per_step=2, min_replay_size=64, max_replay_size=1024, num_evals=1, num_eval_envs=4,
        normalize_observations=True, learning_rate=1e-3, discounting=0.99, seed=0,
        network_factory=lambda *a, **k: sac_networks.make_sac_networks(*a, q_network_layer_norm=True, **k),
        progress_fn=lambda step, metrics: progress.append((step, metrics)),
    )
    _check_training(make_policy, params, progress)
    assert progress[-1][0] >= 400
