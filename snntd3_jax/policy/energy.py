"""An energy proxy for one action of the spiking actor, against the MLP actor of the same size.

Operations are priced with the 45 nm figures of Horowitz (ISSCC 2014): a 32-bit float add,
0.9 pJ, is an accumulate (AC); a 32-bit float multiply-accumulate (3.7 pJ multiply + 0.9 pJ
add), 4.6 pJ, is a MAC. What is counted, per action (one observation, T timesteps):

* Layer 1 is fed real values, so its synapses are MACs. Only nonzero encoded inputs are
  counted (the two-neuron encoder makes at least half of the 36 zero: of each pair
  (max(s, 0), max(-s, 0)) one is 0), and the current is counted as injected at every
  timestep: ``T * nonzero_inputs * H`` MACs. Computing it once and holding it would take
  ``nonzero_inputs * H`` (``macs_per_action_current_held``), since the input does not change.
* Layers 2 and the output are fed spikes, so a synapse costs an AC only when its input neuron
  spikes: ``spikes1 * H`` ACs into layer 2 and ``spikes2 * 3`` into the output integrators
  (spikes summed over the T timesteps).
* The MLP actor (``relu(x W1 + b1)``, ``relu(. W2 + b2)``, ``tanh(. W3 + b3)``) is charged its
  dense MACs, ``36 H + H H + 3 H``, at 4.6 pJ. ``mlp_nonzero_input_energy_pj`` is the same
  with its first layer also skipping zero inputs, the fairer comparison for the first layer.

Not counted, for either network: bias additions (the SAN adds its biases every timestep),
membrane updates, threshold comparisons, activation functions and memory traffic, which on
real hardware often costs more than the arithmetic. It is a proxy, not a measurement.
"""

from __future__ import annotations

import numpy as np

AC_PJ = 0.9  # 32-bit float add, 45 nm (Horowitz, ISSCC 2014)
MAC_PJ = 4.6  # 32-bit float multiply (3.7 pJ) + add (0.9 pJ), 45 nm (Horowitz, ISSCC 2014)


def mlp_macs(inputs: int, hidden: int, outputs: int) -> int:
    """Dense multiply-accumulates of the MLP actor ``inputs -> hidden -> hidden -> outputs``."""
    return inputs * hidden + hidden * hidden + hidden * outputs


def activity_energy(encoded_inputs, spikes1, spikes2, outputs: int) -> dict:
    """The proxy from recorded activity, averaged over the batch.

    ``encoded_inputs`` (B, n_in) are the values fed to layer 1, ``spikes1`` and ``spikes2``
    (T, B, H) the hidden layers' spikes, ``outputs`` the number of output integrators.
    Returns plain floats (counts per action, energies in pJ per action) and, for the spikes
    per timestep, lists of T floats.
    """
    x = np.asarray(encoded_inputs, np.float32)
    s1, s2 = np.asarray(spikes1, np.float32), np.asarray(spikes2, np.float32)
    timesteps, _, hidden = s1.shape
    inputs = x.shape[-1]
    nonzero = float(np.count_nonzero(x, axis=-1).mean())
    per_step1 = s1.sum(axis=-1).mean(axis=-1)  # (T,) spikes of layer 1 at each timestep
    per_step2 = s2.sum(axis=-1).mean(axis=-1)
    spikes_1, spikes_2 = float(per_step1.sum()), float(per_step2.sum())
    macs = timesteps * nonzero * hidden
    synops_2, synops_out = spikes_1 * hidden, spikes_2 * outputs
    acs = synops_2 + synops_out
    energy = MAC_PJ * macs + AC_PJ * acs
    dense = mlp_macs(inputs, s2.shape[-1], outputs)
    mlp_energy = MAC_PJ * dense
    return {
        "timesteps": int(timesteps),
        "hidden": int(hidden),
        "nonzero_inputs_per_action": nonzero,
        "spikes_per_action_layer1": spikes_1,
        "spikes_per_action_layer2": spikes_2,
        "firing_rate_layer1": spikes_1 / (timesteps * hidden),
        "firing_rate_layer2": spikes_2 / (timesteps * s2.shape[-1]),
        "spikes_per_timestep_layer1": [float(v) for v in per_step1],
        "spikes_per_timestep_layer2": [float(v) for v in per_step2],
        "synops_layer2_per_action": synops_2,
        "synops_output_per_action": synops_out,
        "macs_per_action": macs,
        "macs_per_action_current_held": nonzero * hidden,
        "acs_per_action": acs,
        "energy_pj_per_action": energy,
        "mlp_equivalent_macs": float(dense),
        "mlp_equivalent_energy_pj": mlp_energy,
        "mlp_nonzero_input_energy_pj": MAC_PJ * (nonzero * hidden + dense - inputs * hidden),
        "energy_ratio_snn_to_mlp": energy / mlp_energy,
    }


def energy_report(policy, observations: np.ndarray) -> dict:
    """The energy proxy of ``policy`` (a ``snntd3_jax.policy.loader.Policy``) over observations (N, obs).

    For the SAN: ``activity_energy`` of its spikes on these observations, plus
    ``observations`` (N). For the MLP actor: its dense figures only (macs_per_action,
    acs_per_action = 0, energy_pj_per_action).
    """
    from snntd3_jax.learner.encoding import two_neuron_encode

    obs = np.asarray(observations, np.float32)
    if obs.ndim == 1:
        obs = obs[None]
    encoded = two_neuron_encode(obs)
    outputs = int(np.shape(policy.params["params"]["fc3"]["kernel"])[-1])
    if policy.config.network.actor != "snn":
        dense = mlp_macs(encoded.shape[-1], policy.config.network.hidden, outputs)
        return {
            "observations": int(obs.shape[0]),
            "macs_per_action": float(dense),
            "acs_per_action": 0.0,
            "energy_pj_per_action": MAC_PJ * dense,
            "mlp_equivalent_energy_pj": MAC_PJ * dense,
        }
    _, aux = policy.module.apply(policy.params, obs, policy.neuron, return_spikes=True)
    report = {"observations": int(obs.shape[0])}
    report.update(activity_energy(encoded, aux["spikes1"], aux["spikes2"], outputs))
    return report
