"""Spiking primitives: the scanned IF layer against a Python loop, spikes, the surrogate gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from snntd3_jax.learner.encoding import two_neuron_encode
from snntd3_jax.learner.spiking import NeuronParams, integrate_and_fire, spike, surrogate_derivative


def neuron(threshold=1.0, beta=100.0, leak=1.0):
    return NeuronParams(jnp.float32(threshold), jnp.float32(beta), jnp.float32(leak))


def python_if(currents, threshold, leak, reset):
    membrane = np.zeros_like(currents[0])
    out = []
    for current in currents:
        membrane = leak * membrane + current
        s = (membrane >= threshold).astype(np.float32)
        membrane = membrane - s * threshold if reset == "subtract" else membrane * (1 - s)
        out.append(s)
    return np.stack(out)


@pytest.mark.parametrize("reset", ["zero", "subtract"])
@pytest.mark.parametrize("leak", [1.0, 0.8])
def test_scan_equals_python_loop(reset, leak):
    currents = jax.random.uniform(jax.random.PRNGKey(0), (7, 5, 64), minval=-0.5, maxval=1.5)
    spikes = integrate_and_fire(currents, neuron(1.0, 100.0, leak), reset)
    expected = python_if(np.asarray(currents), np.float32(1.0), np.float32(leak), reset)
    np.testing.assert_array_equal(np.asarray(spikes), expected)
    assert set(np.unique(np.asarray(spikes))) <= {0.0, 1.0}
    assert 0.05 < float(spikes.mean()) < 0.95  # the check exercised both outcomes


def test_constant_current_fires_at_the_expected_rate():
    # a current of 0.3 with a threshold of 1 and reset to zero needs four steps per spike
    spikes = integrate_and_fire(jnp.full((12, 1), 0.3), neuron(), "zero")
    np.testing.assert_array_equal(np.asarray(spikes)[:, 0], [0, 0, 0, 1] * 3)


def test_surrogate_gradient_equals_its_formula():
    x = jnp.linspace(-0.2, 0.2, 41)
    for beta in (10.0, 100.0):
        grad = jax.grad(lambda v: jnp.sum(spike(v, jnp.float32(beta))))(x)
        np.testing.assert_allclose(grad, 1.0 / (beta * jnp.abs(x) + 1.0) ** 2, rtol=1e-6)
        np.testing.assert_allclose(grad, surrogate_derivative(x, beta), rtol=1e-6)
    np.testing.assert_array_equal(spike(x, jnp.float32(100.0)), (x >= 0).astype(jnp.float32))


def test_two_neuron_encoder():
    s = jnp.array([[1.5, -2.0, 0.0]])
    np.testing.assert_array_equal(two_neuron_encode(s), [[1.5, 0.0, 0.0, 0.0, 2.0, 0.0]])
    # the one encoder serves numpy arrays too (the policy tools), with the same values and dtype
    host = two_neuron_encode(np.asarray(s))
    assert isinstance(host, np.ndarray) and host.dtype == np.asarray(s).dtype
    np.testing.assert_array_equal(host, np.asarray(two_neuron_encode(s)))
