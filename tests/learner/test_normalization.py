"""A policy trained with observation normalisation loads, and its numpy forward pass applies the statistics."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from snntd3_jax.learner import normalization
from snntd3_jax.config import TrainConfig
from snntd3_jax.policy.nir import ExportError, check_exportable
from snntd3_jax.policy.loader import Policy, numpy_forward, template_params


@pytest.mark.parametrize("actor", ["snn", "mlp"])
def test_numpy_forward_normalises_like_the_flax_actor(actor):
    config = TrainConfig.of(actor=actor, hidden=32, obs_normalization=True)
    variables = template_params(config)
    assert normalization.COLLECTION in variables
    obs = jax.random.normal(jax.random.PRNGKey(1), (64, 18)) * 3.0 + 1.5
    stats = normalization.update_stats(normalization.init_stats(18), obs)
    variables = normalization.set_stats(dict(variables), stats)
    policy = Policy(config, variables, "test", {})
    flax_actions = np.asarray(policy.apply(obs))
    numpy_actions = numpy_forward(config, jax.device_get(variables))(np.asarray(obs))
    np.testing.assert_allclose(numpy_actions, flax_actions, atol=2e-5)
    # the statistics matter: without them the actions differ
    plain = numpy_forward(config, {"params": jax.device_get(variables["params"])})(np.asarray(obs))
    assert np.abs(plain - flax_actions).max() > 1e-3


def test_export_refuses_normalised_policies():
    with pytest.raises(ExportError, match="obs_normalization"):
        check_exportable(TrainConfig.of(obs_normalization=True))
