"""A short CPU run on an easy setting learns: it beats a random policy by a clear margin."""

import pytest
import jax
import jax.numpy as jnp

from snntd3_jax.config import TrainConfig
from snntd3_jax.policy.evaluation import evaluate_mjx
from snntd3_jax.training.trainer import make_train


@pytest.mark.slow
def test_short_run_beats_random_policy_at_a_wide_radius():
    config = TrainConfig.of(
        num_envs=16, hidden=64, timesteps=3, batch_size=128, updates_per_iter=4, buffer_size=50_000,
        warmup_steps=1600, iters_per_chunk=250, total_steps=80_000, episode_length=100,
        success_radius=0.05, eval_episodes=64, actor_lr=1e-3,
    )
    trainer = make_train(config)
    hp = config.hyperparams()
    # Compiled at XLA's default backend optimisation, not conftest.py's level 0: this test is mostly
    # training, which runs about 1.5x slower at level 0 (115 s against 76 s for the file on 2 cores).
    key = jax.random.PRNGKey(0)
    train = jax.jit(trainer.train).lower(key, hp).compile({"xla_backend_optimization_level": 3})
    state, metrics = train(key, hp)
    key = jax.random.PRNGKey(7)  # evaluation targets, not the training seed's
    trained = jax.jit(lambda p: trainer.evaluate(p, key, hp))(state.learner.actor_params).summary()

    def random_policy(obs):
        seed = jnp.sum(obs * 1000).astype(jnp.int32)
        return jax.random.uniform(jax.random.PRNGKey(seed), obs.shape[:-1] + (3,), minval=-1, maxval=1)

    baseline = jax.jit(lambda k: evaluate_mjx(trainer.env, random_policy, k, 64))(key).summary()
    assert bool(metrics.finite.all())
    assert trained["reached_rate"] >= baseline["reached_rate"] + 0.2, (trained, baseline)
    assert trained["final_distance_mm_median"] < 0.6 * baseline["final_distance_mm_median"], (trained, baseline)
