"""The device replay buffer."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from snntd3_jax.learner.buffer import Transition, buffer_add, buffer_init, buffer_sample


def batch(start, n=4):
    ids = jnp.arange(start, start + n, dtype=jnp.float32)
    return Transition(obs=jnp.tile(ids[:, None], (1, 18)), action=jnp.zeros((n, 3)), reward=ids,
                      next_obs=jnp.zeros((n, 18)), terminal=jnp.zeros(n))


def test_add_wraps_around_and_sample_reads_filled_rows():
    buf = buffer_init(8, 18, 3)
    buf = buffer_add(buf, batch(0))
    sample = buffer_sample(buf, jax.random.PRNGKey(0), 256)
    assert set(np.asarray(sample.reward).tolist()) == {0.0, 1.0, 2.0, 3.0}
    buf = jax.jit(buffer_add)(buffer_add(buf, batch(4)), batch(8))
    assert int(buf.size) == 8 and int(buf.position) == 4
    np.testing.assert_array_equal(np.asarray(buf.data.reward), [8, 9, 10, 11, 4, 5, 6, 7])
    sample = buffer_sample(buf, jax.random.PRNGKey(1), 512)
    np.testing.assert_array_equal(np.asarray(sample.obs[:, 0]), np.asarray(sample.reward))


def test_capacity_must_be_a_multiple_of_the_batch():
    with pytest.raises(ValueError, match="multiple"):
        buffer_add(buffer_init(10, 18, 3), batch(0))
