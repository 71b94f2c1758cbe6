"""The spiking actor against a time-stepped reference, the MLP baseline and the critic."""

import jax
import jax.numpy as jnp
import numpy as np

from snntd3_jax.learner.networks import MLPActor, SpikingActor, TwinCritic, make_actor
from snntd3_jax.learner.spiking import NeuronParams

NEURON = NeuronParams(jnp.float32(1.0), jnp.float32(100.0), jnp.float32(1.0))


def scaled_params(actor, key, scale=3.0):
    """Initial parameters scaled up so that the hidden layers spike at a useful rate."""
    params = actor.init(key, jnp.zeros((1, 18)), NEURON)
    return jax.tree.map(lambda p: p * scale, params)


def time_stepped_reference(params, obs, timesteps):
    """All layers advanced together at each timestep, in a Python loop (numpy, float32)."""
    p = jax.tree.map(np.asarray, params["params"])
    x = np.concatenate([np.maximum(obs, 0), np.maximum(-obs, 0)], -1)
    v1 = np.zeros(obs.shape[:-1] + (p["fc1"]["bias"].shape[0],), np.float32)
    v2 = np.zeros_like(v1)
    v_out = np.zeros(obs.shape[:-1] + (3,), np.float32)
    trace, s1_all, s2_all = [], [], []
    for _ in range(timesteps):
        v1 = v1 + (x @ p["fc1"]["kernel"] + p["fc1"]["bias"])
        s1 = (v1 >= 1.0).astype(np.float32)
        v1 = v1 * (1 - s1)
        v2 = v2 + (s1 @ p["fc2"]["kernel"] + p["fc2"]["bias"])
        s2 = (v2 >= 1.0).astype(np.float32)
        v2 = v2 * (1 - s2)
        v_out = v_out + (s2 @ p["fc3"]["kernel"] + p["fc3"]["bias"])  # never reset
        trace.append(v_out.copy())
        s1_all.append(s1)
        s2_all.append(s2)
    return np.tanh(v_out / timesteps), np.stack(trace), np.stack(s1_all), np.stack(s2_all)


def test_scanned_san_equals_time_stepped_loop():
    actor = SpikingActor(hidden=64, timesteps=5)
    params = scaled_params(actor, jax.random.PRNGKey(0))
    obs = np.asarray(jax.random.normal(jax.random.PRNGKey(1), (32, 18)), np.float32)
    action, aux = actor.apply(params, obs, NEURON, return_spikes=True)
    ref_action, ref_trace, ref_s1, ref_s2 = time_stepped_reference(params, obs, 5)
    np.testing.assert_array_equal(np.asarray(aux["spikes1"]), ref_s1)
    np.testing.assert_array_equal(np.asarray(aux["spikes2"]), ref_s2)
    np.testing.assert_allclose(np.asarray(aux["output_membrane"]), ref_trace, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(action), ref_action, rtol=1e-5, atol=1e-6)
    assert set(np.unique(np.asarray(aux["spikes2"]))) == {0.0, 1.0}
    assert np.all(np.abs(np.asarray(action)) <= 1.0)


def test_output_neurons_integrate_without_reset():
    actor = SpikingActor(hidden=32, timesteps=6)
    params = scaled_params(actor, jax.random.PRNGKey(2))
    obs = jax.random.normal(jax.random.PRNGKey(3), (8, 18))
    _, aux = actor.apply(params, obs, NEURON, return_spikes=True)
    p = params["params"]["fc3"]
    increments = np.asarray(aux["spikes2"]) @ np.asarray(p["kernel"]) + np.asarray(p["bias"])
    np.testing.assert_allclose(np.diff(np.asarray(aux["output_membrane"]), axis=0), increments[1:], rtol=1e-5, atol=1e-6)
    # membranes far above any threshold keep growing: nothing resets them
    assert np.abs(np.asarray(aux["output_membrane"])).max() > 1.0


def test_threshold_is_a_traced_argument():
    actor = SpikingActor(hidden=32, timesteps=5)
    params = scaled_params(actor, jax.random.PRNGKey(4))
    obs = jax.random.normal(jax.random.PRNGKey(5), (16, 18))
    apply = jax.jit(lambda th: actor.apply(params, obs, NeuronParams(th, jnp.float32(100.0), jnp.float32(1.0))))
    low, high = apply(jnp.float32(0.5)), apply(jnp.float32(2.0))
    assert apply._cache_size() == 1 and not np.allclose(low, high)


def test_gradient_flows_through_the_spiking_actor():
    actor = SpikingActor(hidden=64, timesteps=5)
    params = scaled_params(actor, jax.random.PRNGKey(6))
    obs = jax.random.normal(jax.random.PRNGKey(7), (64, 18))
    grads = jax.grad(lambda p: jnp.sum(actor.apply(p, obs, NEURON)))(params)
    for layer in ("fc1", "fc2", "fc3"):
        assert float(jnp.abs(grads["params"][layer]["kernel"]).sum()) > 0, layer


def test_mlp_and_critic_shapes():
    obs = jnp.zeros((5, 18))
    mlp = make_actor("mlp", hidden=32)
    assert isinstance(mlp, MLPActor)
    params = mlp.init(jax.random.PRNGKey(0), obs, NEURON)
    assert mlp.apply(params, obs, NEURON).shape == (5, 3)
    critic = TwinCritic(hidden=32)
    cparams = critic.init(jax.random.PRNGKey(1), obs, jnp.zeros((5, 3)))
    assert cparams["params"]["q1"]["Dense_0"]["kernel"].shape == (39, 32)
    obs = jax.random.normal(jax.random.PRNGKey(2), (5, 18))
    q1, q2 = critic.apply(cparams, obs, jnp.zeros((5, 3)))
    assert q1.shape == (5,) and not np.allclose(q1, q2)


def test_network_precision_reaches_every_matmul():
    """With JAX's default at 'highest', network_precision='default' must reach the dots."""
    obs, action = jnp.zeros((4, 18)), jnp.zeros((4, 3))
    for precision, expected in (("default", "DEFAULT"), ("highest", "HIGHEST")):
        actor, critic = make_actor("snn", hidden=8, timesteps=2, precision=precision), TwinCritic(8, precision)
        a_params = actor.init(jax.random.PRNGKey(0), obs, NEURON)
        c_params = critic.init(jax.random.PRNGKey(1), obs, action)
        with jax.default_matmul_precision("highest"):
            texts = [jax.jit(lambda p: actor.apply(p, obs, NEURON)).lower(a_params).as_text(),
                     jax.jit(lambda p: critic.apply(p, obs, action)).lower(c_params).as_text()]
        for text in texts:
            dots = [line for line in text.splitlines() if "dot_general" in line]
            assert dots and all(f"precision = [{expected}, {expected}]" in line for line in dots), dots[:1]


def test_bfloat16_networks_multiply_in_bfloat16_and_keep_float32_elsewhere():
    """network_precision='bfloat16': every dot of both networks on bfloat16 operands with float32
    results; the outputs near the float32 networks' (to bfloat16's ~3 digits, not to float32's)."""
    obs = jax.random.normal(jax.random.PRNGKey(2), (64, 18))
    action = jax.random.uniform(jax.random.PRNGKey(3), (64, 3), minval=-1, maxval=1)
    outputs = {}
    for precision in ("highest", "bfloat16"):
        actor, critic = make_actor("mlp", hidden=32, precision=precision), TwinCritic(32, precision)
        a_params = actor.init(jax.random.PRNGKey(0), obs, NEURON)  # the same keys: the same float32 parameters
        c_params = critic.init(jax.random.PRNGKey(1), obs, action)
        assert all(x.dtype == jnp.float32 for x in jax.tree.leaves((a_params, c_params)))
        with jax.default_matmul_precision("highest"):
            texts = [jax.jit(lambda p: actor.apply(p, obs, NEURON)).lower(a_params).as_text(),
                     jax.jit(lambda p: critic.apply(p, obs, action)).lower(c_params).as_text()]
            outputs[precision] = (np.asarray(actor.apply(a_params, obs, NEURON)), np.asarray(critic.apply(c_params, obs, action)[0]))
        dots = [line for text in texts for line in text.splitlines() if "dot_general" in line]
        assert len(dots) == 3 + 2 * 3  # the actor's three layers, each critic's three
        if precision == "bfloat16":
            assert all("bf16" in line.split("->")[0] and "->" in line and "f32" in line.split("->")[1] for line in dots), dots[:1]
        else:
            assert not any("bf16" in line for line in dots)
    for exact, mixed in zip(outputs["highest"], outputs["bfloat16"]):
        error = np.linalg.norm(mixed - exact) / np.linalg.norm(exact)
        assert 1e-5 < error < 3e-2, error  # rounded like bfloat16, not like float32, and not wrong
    grads = jax.grad(lambda p: jnp.sum(TwinCritic(32, "bfloat16").apply(p, obs, action)[0]))(c_params)
    assert all(g.dtype == jnp.float32 and np.all(np.isfinite(g)) for g in jax.tree.leaves(grads))


def test_the_spiking_actor_runs_in_bfloat16():
    obs = jax.random.normal(jax.random.PRNGKey(2), (16, 18))
    exact, mixed = (make_actor("snn", hidden=32, timesteps=3, precision=p) for p in ("highest", "bfloat16"))
    params = exact.init(jax.random.PRNGKey(0), obs, NEURON)
    with jax.default_matmul_precision("highest"):
        a, b = np.asarray(exact.apply(params, obs, NEURON)), np.asarray(mixed.apply(params, obs, NEURON))
    assert b.dtype == np.float32 and np.all(np.isfinite(b)) and np.all(np.abs(b) <= 1)
    assert not np.array_equal(a, b) and np.mean(np.abs(a - b)) < 0.05  # rounded, so near, not equal
