"""The distributional (C51) critic option: the projection, the TD target, the losses, learning."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import tiny_config  # noqa: E402

from snntd3_jax.learner import distributional  # noqa: E402
from snntd3_jax.learner.buffer import Transition, buffer_add, buffer_init  # noqa: E402
from snntd3_jax.config import TrainConfig  # noqa: E402
from snntd3_jax.learner.networks import TwinCritic, make_actor  # noqa: E402
from snntd3_jax.learner.td3 import TD3, neuron_params  # noqa: E402
from snntd3_jax.training.trainer import make_train  # noqa: E402


def c51_loop(probs, reward, discount, values):
    """The projection as Bellemare et al. write it: floor and ceiling atoms, one atom at a time."""
    v_min, v_max, n = values[0], values[-1], len(values)
    width = (v_max - v_min) / (n - 1)
    out = np.zeros_like(probs, dtype=np.float64)
    for row in range(probs.shape[0]):
        for j in range(n):
            tz = min(max(reward[row] + discount[row] * values[j], v_min), v_max)
            b = (tz - v_min) / width
            lower, upper = int(np.floor(b)), int(np.ceil(b))
            if lower == upper:
                out[row, lower] += probs[row, j]
            else:
                out[row, lower] += probs[row, j] * (upper - b)
                out[row, upper] += probs[row, j] * (b - lower)
    return out


def test_projection_equals_the_per_atom_loop_and_keeps_mass():
    rng = np.random.default_rng(0)
    values = np.linspace(-10.0, 10.0, 21)
    probs = rng.dirichlet(np.ones(21), size=12).astype(np.float32)
    reward = rng.uniform(-15, 15, 12).astype(np.float32)  # some shifted atoms fall outside the support
    discount = np.array([0.0, 1.0, 0.99, 0.5] * 3, np.float32)  # 0: a terminal step
    got = np.asarray(distributional.project(jnp.asarray(probs), jnp.asarray(reward), jnp.asarray(discount),
                                            jnp.asarray(values, jnp.float32)))
    np.testing.assert_allclose(got, c51_loop(probs, reward, discount, values), atol=2e-6)
    np.testing.assert_allclose(got.sum(-1), 1.0, atol=1e-6)
    assert got.min() >= 0.0


def test_projection_keeps_the_mean_when_nothing_is_clipped():
    values = jnp.linspace(-10.0, 10.0, 41)
    probs = jax.nn.softmax(jax.random.normal(jax.random.PRNGKey(0), (5, 41)) * 0.2, axis=-1)
    reward, discount = jnp.array([0.3, -1.7, 0.0, 2.2, -0.05]), jnp.full(5, 0.5)  # |r| + 0.5 * 10 < 10
    projected = distributional.project(probs, reward, discount, values)
    np.testing.assert_allclose(jnp.sum(projected * values, -1), reward + 0.5 * jnp.sum(probs * values, -1), atol=1e-4)
    # a terminal step (discount 0): all the probability on the two atoms either side of the reward
    terminal = distributional.project(probs[:1], jnp.array([1.25]), jnp.zeros(1), values)
    np.testing.assert_allclose(terminal[0, 22:24], [0.5, 0.5], atol=1e-6)  # atoms 1.0 and 1.5
    assert float(jnp.sum(terminal[0, :22]) + jnp.sum(terminal[0, 24:])) < 1e-6


def test_distributional_target_projects_the_target_critic_with_the_lower_mean():
    values = distributional.support(31, -5.0, 5.0)
    td3 = TD3(make_actor("mlp", hidden=32), TwinCritic(hidden=32, atoms=31), policy_delay=2, batch_size=8, values=values)
    state = td3.init(jax.random.PRNGKey(0), 18, 3)
    leaves, tree = jax.tree.flatten(state.target_critic_params)  # targets unlike the online critics, and unlike each other
    noise = [0.3 * jax.random.normal(key, x.shape) for key, x in zip(jax.random.split(jax.random.PRNGKey(9), len(leaves)), leaves)]
    state = state.replace(target_critic_params=jax.tree.unflatten(tree, [x + e for x, e in zip(leaves, noise)]))
    k = jax.random.split(jax.random.PRNGKey(1), 4)
    n = 64
    batch = Transition(obs=jax.random.normal(k[0], (n, 18)), action=jax.random.uniform(k[1], (n, 3), minval=-1, maxval=1),
                       reward=jax.random.normal(k[2], (n,)), next_obs=3.0 * jax.random.normal(k[3], (n, 18)),
                       terminal=(jnp.arange(n) % 4 == 1).astype(jnp.float32))
    hp = TrainConfig().replace(gamma=0.9, policy_noise=0.0).hyperparams()
    got = td3.td_target(state, batch, jax.random.PRNGKey(2), hp)
    assert got.shape == (n, 31)

    next_action = td3.actor.apply(state.target_actor_params, batch.next_obs, neuron_params(hp))
    q1, q2 = td3.critic.apply(state.target_critic_params, batch.next_obs, next_action)
    m1, m2 = distributional.expected_value(q1, values), distributional.expected_value(q2, values)
    assert bool(jnp.any(m1 < m2)) and bool(jnp.any(m2 < m1)), "both critics should be the lower one somewhere"
    lower = np.where(np.asarray(m1 <= m2)[:, None], np.asarray(jax.nn.softmax(q1)), np.asarray(jax.nn.softmax(q2)))
    expected = c51_loop(lower, np.asarray(batch.reward), 0.9 * (1 - np.asarray(batch.terminal)), np.asarray(values))
    np.testing.assert_allclose(np.asarray(got), expected, atol=2e-6)


def test_distributional_critic_converges_to_the_discounted_constant_reward():
    # reward 1 forever with gamma 0.5: Q = 2 everywhere, and its distribution is a point mass there
    values = distributional.support(51, -5.0, 5.0)
    td3 = TD3(make_actor("mlp", hidden=32), TwinCritic(hidden=32, atoms=51), policy_delay=2, batch_size=64, values=values)
    state = td3.init(jax.random.PRNGKey(3), 18, 3)
    k = jax.random.split(jax.random.PRNGKey(4), 3)
    n = 512
    buffer = buffer_add(buffer_init(n, 18, 3), Transition(
        obs=jax.random.normal(k[0], (n, 18)), action=jax.random.uniform(k[1], (n, 3), minval=-1, maxval=1),
        reward=jnp.ones(n), next_obs=jax.random.normal(k[2], (n, 18)), terminal=jnp.zeros(n)))
    update = jax.jit(lambda s, key, p: td3.update(s, buffer, key, p, 20))
    for i in range(60):
        hp = TrainConfig().replace(gamma=0.5, tau=0.1, critic_lr=1e-3 if i < 30 else 3e-4).hyperparams()
        state, info = update(state, jax.random.PRNGKey(10 + i), hp)
    assert update._cache_size() == 1
    q1, q2 = td3.critic.apply(state.critic_params, buffer.data.obs[:256], buffer.data.action[:256])
    for logits in (q1, q2):
        mean = np.asarray(distributional.expected_value(logits, values))
        assert abs(mean.mean() - 2.0) < 0.1 and np.abs(mean - 2.0).mean() < 0.15, (mean.mean(), np.abs(mean - 2.0).mean())
        # the learned distribution concentrates on the atoms either side of 2 (1.8 and 2.0, 2.2)
        probs = np.asarray(jax.nn.softmax(logits))
        assert probs[:, 34:37].sum(-1).mean() > 0.8
    assert float(info.q_mean) == pytest.approx(2.0, abs=0.15)  # the logged Q is the mean, not a logit


def test_config_checks_and_builds_the_distributional_critic():
    with pytest.raises(ValueError, match="critic_atoms"):
        TrainConfig.of(critic_atoms=1)
    with pytest.raises(ValueError, match="critic_v_min"):
        TrainConfig.of(critic_atoms=51, critic_v_min=5.0, critic_v_max=5.0)
    trainer = make_train(tiny_config(critic_atoms=11, critic_v_min=-2.0, critic_v_max=3.0))
    np.testing.assert_allclose(trainer.td3.values, np.linspace(-2.0, 3.0, 11), atol=1e-6)
    learner = jax.eval_shape(lambda key: trainer.td3.init(key, 18, 3), jax.random.PRNGKey(0))
    assert learner.critic_params["params"]["q1"]["Dense_2"]["kernel"].shape[-1] == 11
    assert make_train(tiny_config()).td3.values is None


def test_trainer_chunk_updates_the_distributional_critics():
    config = tiny_config(critic_atoms=11, critic_v_min=-50.0, critic_v_max=100.0, warmup_steps=0)
    trainer = make_train(config)
    hp = config.hyperparams()
    state = trainer.init(jax.random.PRNGKey(0), hp)
    after, metrics = jax.jit(trainer.chunk)(state, hp)
    assert bool(metrics.finite)
    assert int(after.learner.critic_updates) == config.program.iters_per_chunk * config.td3.updates_per_iter
    kernel = lambda s: s.learner.critic_params["params"]["q1"]["Dense_2"]["kernel"]  # noqa: E731
    assert kernel(after).shape[-1] == 11 and not np.allclose(kernel(after), kernel(state))
