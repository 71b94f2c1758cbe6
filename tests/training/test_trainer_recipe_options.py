"""The FastTD3-recipe options of TrainConfig do what their docstrings say."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import tiny_config  # noqa: E402

from snntd3_jax.learner import normalization  # noqa: E402
from snntd3_jax.learner.buffer import Transition, buffer_add, buffer_init, buffer_sample, buffer_sample_nstep  # noqa: E402
from snntd3_jax.checkpoints import RunCheckpoints  # noqa: E402
from snntd3_jax.config import TrainConfig  # noqa: E402
from snntd3_jax.learner.networks import Critic, TwinCritic, make_actor  # noqa: E402
from snntd3_jax.learner.spiking import NeuronParams  # noqa: E402
from snntd3_jax.learner.td3 import TD3  # noqa: E402
from snntd3_jax.training.trainer import make_train  # noqa: E402

NEURON = NeuronParams(jnp.float32(1.0), jnp.float32(100.0), jnp.float32(1.0))


# -- n-step returns --------------------------------------------------------------------
def write_iterations(num_envs, slots, rewards, ends, terminals):
    """A buffer of ``slots`` iterations written one iteration (num_envs rows) at a time."""
    buffer = buffer_init(num_envs * slots, 18, 3, episode_ends=True)
    for t in range(rewards.shape[0]):
        obs = np.zeros((num_envs, 18), np.float32)
        obs[:, 0] = t  # obs[0] = iteration, obs[1] = env: next_obs tells which step it came from
        obs[:, 1] = np.arange(num_envs)
        buffer = buffer_add(buffer, Transition(
            obs=jnp.asarray(obs), action=jnp.zeros((num_envs, 3)), reward=jnp.asarray(rewards[t]),
            next_obs=jnp.asarray(obs + np.array([0.5] + [0] * 17, np.float32)),
            terminal=jnp.asarray(terminals[t]), episode_end=jnp.asarray(ends[t])))
    return buffer


def test_nstep_return_of_a_hand_computed_case():
    # 2 envs, 5 iterations. env 0: episode ends (time limit) at t=1. env 1: terminates at t=3.
    rewards = np.array([[1, 10], [2, 20], [3, 30], [4, 40], [5, 50]], np.float32)
    ends = np.array([[0, 0], [1, 0], [0, 0], [0, 1], [0, 0]], np.float32)
    terminals = np.array([[0, 0], [0, 0], [0, 0], [0, 1], [0, 0]], np.float32)
    buffer = write_iterations(2, 8, rewards, ends, terminals)
    g = 0.5
    batch, discount = buffer_sample_nstep(buffer, jax.random.PRNGKey(0), 512, 3, 2, jnp.float32(g))
    t, env = np.asarray(batch.obs[:, 0]).astype(int), np.asarray(batch.obs[:, 1]).astype(int)
    expected = {  # (t, env): (reward, discount, iteration of next_obs, terminal)
        (0, 0): (1 + g * 2, g**2, 1, 0),  # stops at the time limit of t=1, bootstraps from its final obs
        (1, 0): (2, g, 1, 0),
        (2, 0): (3 + g * 4 + g**2 * 5, g**3, 4, 0),
        (3, 0): (4 + g * 5, g**2, 4, 0),  # t=4 is the newest row: nothing after it yet
        (4, 0): (5, g, 4, 0),
        (0, 1): (10 + g * 20 + g**2 * 30, g**3, 2, 0),
        (1, 1): (20 + g * 30 + g**2 * 40, g**3, 3, 1),  # the termination at t=3: no bootstrap
        (2, 1): (30 + g * 40, g**2, 3, 1),
        (3, 1): (40, g, 3, 1),
        (4, 1): (50, g, 4, 0),
    }
    seen = set()
    for i in range(512):
        reward, disc, nxt, term = expected[(t[i], env[i])]
        seen.add((t[i], env[i]))
        assert float(batch.reward[i]) == pytest.approx(reward), (t[i], env[i])
        assert float(discount[i]) == pytest.approx(disc)
        assert float(batch.next_obs[i, 0]) == nxt + 0.5 and float(batch.next_obs[i, 1]) == env[i]
        assert float(batch.terminal[i]) == term
    assert seen == set(expected)  # every row was drawn at least once


def test_nstep_after_the_buffer_wrapped_and_one_step_case():
    # 3 slots, 5 iterations written: slots hold t = 3, 4, 2; the newest is t=4 (slot 1)
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(5, 2)).astype(np.float32)
    zeros = np.zeros((5, 2), np.float32)
    buffer = write_iterations(2, 3, rewards, zeros, zeros)
    g = 0.9
    batch, discount = buffer_sample_nstep(buffer, jax.random.PRNGKey(1), 256, 3, 2, jnp.float32(g))
    for i in range(256):
        t, env = int(batch.obs[i, 0]), int(batch.obs[i, 1])
        steps = range(t, min(t + 3, 5))  # never past the newest iteration, never into overwritten ones
        assert float(batch.reward[i]) == pytest.approx(sum(g ** (s - t) * rewards[s, env] for s in steps), rel=1e-5)
        assert float(discount[i]) == pytest.approx(g ** len(steps))
        assert float(batch.next_obs[i, 0]) == max(steps) + 0.5
    one, disc1 = buffer_sample_nstep(buffer, jax.random.PRNGKey(2), 64, 1, 2, jnp.float32(g))
    plain = buffer_sample(buffer, jax.random.PRNGKey(2), 64)
    for x, y in ((one.obs, plain.obs), (one.reward, plain.reward), (one.next_obs, plain.next_obs)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_allclose(np.asarray(disc1), g)


def test_nstep_target_bootstraps_with_gamma_to_the_m():
    td3 = TD3(make_actor("mlp", 16), TwinCritic(16), 2, 8)
    state = td3.init(jax.random.PRNGKey(0), 18, 3)
    hp = TrainConfig.of(gamma=0.9).hyperparams()
    k = jax.random.split(jax.random.PRNGKey(1), 3)
    batch = Transition(obs=jax.random.normal(k[0], (8, 18)), action=jnp.zeros((8, 3)), reward=jax.random.normal(k[1], (8,)),
                       next_obs=jax.random.normal(k[2], (8, 18)), terminal=jnp.zeros(8))
    one = td3.td_target(state, batch, k[0], hp)
    three = td3.td_target(state, batch, k[0], hp, discount=jnp.full(8, 0.9**3))
    np.testing.assert_allclose(np.asarray(three - batch.reward), np.asarray(one - batch.reward) * 0.81, rtol=1e-5)


def test_nstep_training_config_runs_and_is_checked():
    with pytest.raises(ValueError, match="n_step"):
        TrainConfig.of(n_step=0)
    trainer = make_train(tiny_config(n_step=3))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), trainer.config.hyperparams())
    assert state.buffer.data.episode_end is not None
    assert make_train(tiny_config()).td3.n_step == 1


@pytest.mark.slow  # lowers a whole chunk (about 15 s on two cores)
def test_bfloat16_networks_reach_the_training_chunks_dots_and_leave_the_physics_float32():
    trainer = make_train(tiny_config(network_precision="bfloat16"))
    hp = trainer.config.hyperparams()
    state = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), hp)
    text = jax.jit(trainer.chunk).lower(state, hp).as_text()
    dots = [line for line in text.splitlines() if "dot_general" in line and "->" in line]
    operands = [line.split("->")[0] for line in dots]
    assert any("bf16" in o for o in operands), "no network matmul on bfloat16 operands"
    assert any("bf16" not in o for o in operands), "the physics' matmuls must stay float32"
    assert all("f32" in line.split("->")[1] for line in dots)  # every product summed and returned in float32


# -- per-env exploration noise ---------------------------------------------------------
def test_per_env_stds_lie_in_the_range_differ_and_are_redrawn_at_episode_ends():
    config = tiny_config(num_envs=8, exploration_noise_min=0.05, exploration_noise_max=0.3, warmup_steps=0)
    trainer = make_train(config)
    hp = config.hyperparams()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    std = np.asarray(state.exploration_std)
    assert std.shape == (8,) and np.all((std >= 0.05) & (std <= 0.3)) and len(np.unique(std)) == 8
    # env 0 is one step from its time limit, the others are not
    steps = np.zeros(8, np.int32)
    steps[0] = config.env.episode_length - 1
    state = state.replace(env_state=state.env_state.replace(steps=jnp.asarray(steps)))
    after, _ = jax.jit(trainer._collect)(state, hp)
    new = np.asarray(after.exploration_std)
    assert bool(after.env_state.episode_done[0]) and not bool(after.env_state.episode_done[1:].any())
    assert new[0] != std[0] and 0.05 <= new[0] <= 0.3
    np.testing.assert_array_equal(new[1:], std[1:])
    # without a range there is no per-env std (the state's structure: traced, not run)
    assert jax.eval_shape(make_train(tiny_config()).init, jax.random.PRNGKey(0), hp).exploration_std is None


def test_noise_range_is_checked():
    with pytest.raises(ValueError, match="exceeds"):
        TrainConfig.of(exploration_noise_min=0.5, exploration_noise_max=0.1)


# -- critic widths and layer norm ------------------------------------------------------
def test_critic_widths_and_layer_norm():
    obs, action = jax.random.normal(jax.random.PRNGKey(0), (6, 18)), jnp.zeros((6, 3))
    critic = TwinCritic(16, widths=(32, 16, 8), layer_norm=True)
    params = critic.init(jax.random.PRNGKey(1), obs, action)["params"]["q1"]
    assert [params[f"Dense_{i}"]["kernel"].shape for i in range(4)] == [(39, 32), (32, 16), (16, 8), (8, 1)]
    assert {"LayerNorm_0", "LayerNorm_1", "LayerNorm_2"} <= set(params)
    assert TrainConfig.of(critic_widths="1024,512,256").network.critic_hidden_sizes == (1024, 512, 256)
    assert TrainConfig.of(hidden=64).network.critic_hidden_sizes == (64, 64)
    with pytest.raises(ValueError, match="critic_widths"):
        TrainConfig.of(critic_widths="256,x")
    # layer norm removes the scale of a layer's input: scaling the first layer leaves Q unchanged
    for layer_norm in (True, False):
        single = Critic(16, widths=(16, 16), layer_norm=layer_norm)
        p = single.init(jax.random.PRNGKey(2), obs, action)
        scaled = jax.tree_util.tree_map_with_path(
            lambda path, x: x * 7.0 if "Dense_0" in jax.tree_util.keystr(path) else x, p)
        same = np.allclose(single.apply(p, obs, action), single.apply(scaled, obs, action), rtol=1e-4, atol=1e-5)
        assert same == layer_norm


# -- observation normalisation ---------------------------------------------------------
def test_running_statistics_equal_those_of_all_observations():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, size=(n, 18)).astype(np.float32) for n in (4, 16, 7)]
    stats = normalization.init_stats(18)
    for b in batches:
        stats = normalization.update_stats(stats, jnp.asarray(b))
    every = np.concatenate(batches)
    np.testing.assert_allclose(np.asarray(stats["mean"]), every.mean(0), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(stats["var"]), every.var(0), rtol=1e-4)
    assert float(stats["count"]) == 27


def test_actor_normalises_its_input_and_the_update_does_not_learn_the_statistics():
    obs = jax.random.normal(jax.random.PRNGKey(0), (8, 18)) * 5 + 2
    normed, plain = make_actor("mlp", 16, obs_norm=True), make_actor("mlp", 16)
    variables = normed.init(jax.random.PRNGKey(1), obs, NEURON)
    stats = normalization.update_stats(variables["obs_norm"], obs)
    variables = normalization.set_stats(variables, stats)
    np.testing.assert_allclose(np.asarray(normed.apply(variables, obs, NEURON)),
                               np.asarray(plain.apply({"params": variables["params"]}, normalization.normalize(stats, obs), NEURON)),
                               rtol=1e-6)
    td3 = TD3(normed, TwinCritic(16), 2, 16)
    state = td3.init(jax.random.PRNGKey(2), 18, 3)
    state = state.replace(actor_params=variables, target_actor_params=variables)
    buffer = buffer_add(buffer_init(8, 18, 3), Transition(obs=obs, action=jnp.zeros((8, 3)), reward=jnp.ones(8),
                                                         next_obs=obs, terminal=jnp.zeros(8)))
    state, _ = td3.update(state, buffer, jax.random.PRNGKey(3), TrainConfig().hyperparams(), 4)
    for name in ("mean", "var", "count"):
        np.testing.assert_allclose(np.asarray(state.actor_params["obs_norm"][name]), np.asarray(stats[name]), rtol=1e-6)
    assert not np.allclose(state.actor_params["params"]["fc1"]["kernel"], variables["params"]["fc1"]["kernel"])


@pytest.mark.slow  # compiles and checkpoints a trainer (35 s on two cores)
def test_trainer_collects_statistics_and_checkpoints_them(tmp_path):
    config = tiny_config(obs_normalization=True)
    trainer = make_train(config)
    hp = config.hyperparams()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
    state, _ = jax.jit(trainer.chunk)(state, hp)
    stats = state.learner.actor_params["obs_norm"]
    assert float(stats["count"]) == config.program.iters_per_chunk * config.env.num_envs
    assert float(jnp.abs(stats["mean"]).sum()) > 0
    checkpoints = RunCheckpoints(tmp_path)
    checkpoints.save(1, state, {"chunk": 1})
    template = jax.jit(trainer.init)(jax.random.PRNGKey(1), hp)
    restored, _ = checkpoints.restore(template)
    checkpoints.close()
    np.testing.assert_array_equal(np.asarray(restored.learner.actor_params["obs_norm"]["mean"]), np.asarray(stats["mean"]))
