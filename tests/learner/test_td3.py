"""TD3 on hand-made batches and probe problems whose Q-values are known in closed form."""


import jax
import jax.numpy as jnp
import numpy as np

from snntd3_jax.learner.buffer import Transition, buffer_add, buffer_init
from snntd3_jax.config import TrainConfig
from snntd3_jax.learner.networks import TwinCritic, make_actor
from snntd3_jax.learner.td3 import TD3


def make_td3(actor="snn", hidden=32, batch_size=64):
    return TD3(make_actor(actor, hidden=hidden, timesteps=4), TwinCritic(hidden=hidden), policy_delay=2, batch_size=batch_size)


def hp(**changes):
    return TrainConfig().replace(**changes).hyperparams()


def random_batch(key, n=8, terminal=None):
    k = jax.random.split(key, 4)
    return Transition(
        obs=jax.random.normal(k[0], (n, 18)), action=jax.random.uniform(k[1], (n, 3), minval=-1, maxval=1),
        reward=jax.random.normal(k[2], (n,)), next_obs=jax.random.normal(k[3], (n, 18)),
        terminal=jnp.zeros(n) if terminal is None else terminal,
    )


def test_td_target_matches_hand_computation():
    td3 = make_td3()
    state = td3.init(jax.random.PRNGKey(0), 18, 3)
    # distinct targets so that the test notices which network is used
    state = state.replace(target_critic_params=jax.tree.map(lambda p: p + 0.05, state.target_critic_params))
    batch = random_batch(jax.random.PRNGKey(1), terminal=jnp.array([0, 1, 0, 0, 1, 0, 0, 0], jnp.float32))
    params = hp(gamma=0.9, policy_noise=0.7, noise_clip=0.3)
    key = jax.random.PRNGKey(2)
    got = np.asarray(td3.td_target(state, batch, key, params))

    a = np.asarray(td3.actor.apply(state.target_actor_params, batch.next_obs, td3_neuron(params)))
    noise = np.clip(0.7 * np.asarray(jax.random.normal(key, a.shape)), -0.3, 0.3)
    a_smooth = np.clip(a + noise, -1, 1)
    q1, q2 = (np.asarray(q) for q in td3.critic.apply(state.target_critic_params, batch.next_obs, jnp.asarray(a_smooth)))
    expected = np.asarray(batch.reward) + 0.9 * (1 - np.asarray(batch.terminal)) * np.minimum(q1, q2)
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    terminal = np.asarray(batch.terminal) == 1
    np.testing.assert_allclose(got[terminal], np.asarray(batch.reward)[terminal], rtol=1e-6)


def td3_neuron(params):
    from snntd3_jax.learner.td3 import neuron_params

    return neuron_params(params)


def fill(buffer, key, reward_fn, terminal, n=512):
    k = jax.random.split(key, 3)
    obs = jax.random.normal(k[0], (n, 18))
    action = jax.random.uniform(k[1], (n, 3), minval=-1, maxval=1)
    batch = Transition(obs=obs, action=action, reward=reward_fn(action), next_obs=jax.random.normal(k[2], (n, 18)),
                       terminal=jnp.full(n, float(terminal)))
    return buffer_add(buffer, batch)


def test_critic_converges_to_the_discounted_constant_reward():
    # reward 1 forever with gamma 0.5: Q = 1 / (1 - 0.5) = 2 for every state and action
    td3 = make_td3("mlp")
    state = td3.init(jax.random.PRNGKey(3), 18, 3)
    buffer = fill(buffer_init(512, 18, 3), jax.random.PRNGKey(4), lambda a: jnp.ones(a.shape[0]), terminal=False)
    update = jax.jit(lambda s, k, p: td3.update(s, buffer, k, p, 20))
    for i in range(80):  # the learning rate is traced: lowering it for the second half does not recompile
        params = hp(gamma=0.5, tau=0.1, critic_lr=1e-3 if i < 40 else 1e-4)
        state, info = update(state, jax.random.PRNGKey(10 + i), params)
    assert update._cache_size() == 1
    for q in td3.critic.apply(state.critic_params, buffer.data.obs[:256], buffer.data.action[:256]):
        error = np.asarray(q) - 2.0
        # within 5%; the clipped double-Q minimum biases it slightly low, as TD3 intends
        assert abs(error.mean()) < 0.1 and np.abs(error).mean() < 0.1, (error.mean(), np.abs(error).mean())


def test_spiking_actor_learns_the_best_action_of_a_bandit():
    # one-step episodes, reward -|a - a*|^2: Q(s, a) is the reward and the best action is a*
    best = jnp.array([0.5, 0.0, -0.3])
    td3 = make_td3("snn", hidden=64)
    state = td3.init(jax.random.PRNGKey(5), 18, 3)
    buffer = fill(buffer_init(2048, 18, 3), jax.random.PRNGKey(6), lambda a: -jnp.sum((a - best) ** 2, -1), True, n=2048)
    params = hp(actor_lr=3e-3, critic_lr=3e-3, surrogate_beta=10.0)
    obs = buffer.data.obs[:256]
    before = float(jnp.mean(jnp.sum((td3.act(state.actor_params, obs, params) - best) ** 2, -1)))
    update = jax.jit(lambda s, k: td3.update(s, buffer, k, params, 50))
    for i in range(30):
        state, info = update(state, jax.random.PRNGKey(100 + i))
    after = float(jnp.mean(jnp.sum((td3.act(state.actor_params, obs, params) - best) ** 2, -1)))
    assert after < 0.05 and after < 0.1 * before, (before, after)
