"""The energy proxy against a hand count on a network small enough to follow every spike."""

import jax.numpy as jnp
import numpy as np
import pytest

from snntd3_jax.config import TrainConfig
from snntd3_jax.policy.energy import AC_PJ, MAC_PJ, activity_energy, energy_report, mlp_macs
from snntd3_jax.policy.loader import Policy


def hand_policy(actor="snn"):
    """1 observation -> 2 encoded inputs -> IF(3) -> IF(3) -> 3 integrators, T = 3.

    For obs 0.5: x = (0.5, 0), layer-1 currents (1.0, 0.5, 0.25) at every step:
      neuron a: v = 1, 1, 1        -> spikes at t = 0, 1, 2
      neuron b: v = 0.5, 1.0, 0.5  -> spike at t = 1
      neuron c: v = 0.25, 0.5, 0.75 -> none               layer 1: 1, 2, 1 spikes (4)
    layer-2 currents s1_t W2: (0.5, 0.5, 0), (1.0, 0.5, 0), (0.5, 0.5, 0):
      neuron a: v = 0.5, 1.5 -> spike at t = 1, then 0.5
      neuron b: v = 0.5, 1.0 -> spike at t = 1, then 0.5   layer 2: 0, 2, 0 spikes (2)
    For obs -0.5: x = (0, 0.5) meets a zero row of W1: no current, no spike.
    """
    config = TrainConfig.of(actor=actor, hidden=3, timesteps=3)
    params = {"params": {
        "fc1": {"kernel": jnp.array([[2.0, 1.0, 0.5], [0.0, 0.0, 0.0]]), "bias": jnp.zeros(3)},
        "fc2": {"kernel": jnp.array([[0.5, 0.5, 0.0], [0.5, 0.0, 0.0], [9.0, 9.0, 9.0]]), "bias": jnp.zeros(3)},
        "fc3": {"kernel": jnp.array([[0.3, -0.2, 0.1], [0.1, 0.4, -0.3], [1.0, 1.0, 1.0]]), "bias": jnp.zeros(3)},
    }}
    return Policy(config=config, params=params, source="hand", info={})


def test_hand_count_of_one_action():
    report = energy_report(hand_policy(), np.array([[0.5]], np.float32))
    assert report["nonzero_inputs_per_action"] == 1.0
    assert report["spikes_per_timestep_layer1"] == [1.0, 2.0, 1.0]
    assert report["spikes_per_timestep_layer2"] == [0.0, 2.0, 0.0]
    assert report["spikes_per_action_layer1"] == 4.0 and report["spikes_per_action_layer2"] == 2.0
    assert report["firing_rate_layer1"] == pytest.approx(4 / 9) and report["firing_rate_layer2"] == pytest.approx(2 / 9)
    assert report["synops_layer2_per_action"] == 4 * 3  # each layer-1 spike reaches 3 neurons
    assert report["synops_output_per_action"] == 2 * 3  # each layer-2 spike reaches 3 integrators
    assert report["acs_per_action"] == 18.0
    assert report["macs_per_action"] == 3 * 1 * 3  # T x nonzero inputs x H
    assert report["macs_per_action_current_held"] == 3.0
    assert report["energy_pj_per_action"] == pytest.approx(9 * 4.6 + 18 * 0.9)  # 57.6 pJ
    assert report["mlp_equivalent_macs"] == 2 * 3 + 3 * 3 + 3 * 3
    assert report["mlp_equivalent_energy_pj"] == pytest.approx(24 * 4.6)  # 110.4 pJ
    assert report["mlp_nonzero_input_energy_pj"] == pytest.approx((1 * 3 + 9 + 9) * 4.6)
    assert report["energy_ratio_snn_to_mlp"] == pytest.approx(57.6 / 110.4)
    assert all(type(v) in (float, int, list) for v in report.values())


def test_batch_means_and_silent_inputs():
    report = energy_report(hand_policy(), np.array([[0.5], [-0.5], [0.0]], np.float32))
    assert report["observations"] == 3
    assert report["nonzero_inputs_per_action"] == pytest.approx(2 / 3)  # obs 0 encodes to (0, 0)
    assert report["spikes_per_action_layer1"] == pytest.approx(4 / 3)
    assert report["spikes_per_timestep_layer2"] == pytest.approx([0.0, 2 / 3, 0.0])
    assert report["macs_per_action"] == pytest.approx(3 * (2 / 3) * 3)
    assert report["acs_per_action"] == pytest.approx(18 / 3)
    assert report["energy_pj_per_action"] == pytest.approx(MAC_PJ * 6 + AC_PJ * 6)


def test_activity_energy_from_recorded_spikes():
    rng = np.random.default_rng(0)
    spikes1 = (rng.random((5, 10, 8)) < 0.3).astype(np.float32)
    spikes2 = (rng.random((5, 10, 8)) < 0.1).astype(np.float32)
    x = np.where(rng.random((10, 6)) < 0.5, rng.normal(size=(10, 6)), 0.0)
    report = activity_energy(x, spikes1, spikes2, outputs=3)
    assert report["spikes_per_action_layer1"] == pytest.approx(spikes1.sum() / 10)
    assert report["firing_rate_layer2"] == pytest.approx(spikes2.mean())
    assert report["acs_per_action"] == pytest.approx((spikes1.sum() * 8 + spikes2.sum() * 3) / 10)
    assert report["macs_per_action"] == pytest.approx(5 * np.count_nonzero(x) / 10 * 8)


def test_mlp_actor_is_charged_dense_macs():
    report = energy_report(hand_policy("mlp"), np.zeros((4, 1), np.float32))
    assert report["macs_per_action"] == mlp_macs(2, 3, 3) == 24
    assert report["acs_per_action"] == 0.0 and report["energy_pj_per_action"] == pytest.approx(24 * MAC_PJ)
    assert mlp_macs(36, 256, 3) == 36 * 256 + 256 * 256 + 256 * 3
