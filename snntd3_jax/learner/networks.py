"""The spiking actor network (SAN), the MLP baseline actor and the twin deep critic.

Both actors share one interface, ``apply(params, obs, neuron) -> action``: obs (..., 18),
``neuron`` a ``NeuronParams`` (ignored by the MLP), action (..., 3) in [-1, 1].

The SAN (Park et al. 2025, after Akl et al. 2023): the two-neuron encoder turns 18 values
into 36 input currents, injected unchanged at each of T timesteps; two hidden layers of IF
neurons; three output neurons with an infinite threshold, whose membrane sums their weighted
input spikes over the T timesteps without decay. The action is that final membrane
potential divided by T (a rate) and squashed by tanh into the torque limits.

Layers are simulated one after the other over the whole time window. For a feedforward
network this is the same computation as stepping all layers together at each timestep
(tests/learner/test_networks.py checks it against such a loop) and gives larger matrix products.
"""

from __future__ import annotations

import functools

import flax.linen as nn
import jax
import jax.numpy as jnp

from snntd3_jax.learner import normalization
from snntd3_jax.learner.encoding import two_neuron_encode
from snntd3_jax.learner.spiking import NeuronParams, integrate_and_fire


BFLOAT16 = "bfloat16"  # a network precision of its own: bfloat16 operands, float32 sums (see dense_layer)


def bfloat16_dot_general(lhs, rhs, dimension_numbers, precision=None, preferred_element_type=None):
    """``lax.dot_general`` on bfloat16 copies of its operands, accumulated and returned in float32:
    mixed precision for the networks' matmuls (the parameters, the Adam state and everything
    between the matmuls stay float32). ``precision`` is unused: bfloat16 operands are the choice."""
    del precision, preferred_element_type
    return jax.lax.dot_general(lhs.astype(jnp.bfloat16), rhs.astype(jnp.bfloat16), dimension_numbers,
                               preferred_element_type=jnp.float32)


def dense_layer(precision: str | None):
    """``nn.Dense`` with the networks' matmul precision: a JAX precision ('highest', 'high',
    'default'; None for JAX's default), or ``BFLOAT16`` for bfloat16 operands with float32 sums."""
    if precision == BFLOAT16:
        return functools.partial(nn.Dense, dot_general=bfloat16_dot_general)
    return functools.partial(nn.Dense, precision=precision)


def _normalized_input(module: nn.Module, obs: jax.Array) -> jax.Array:
    """``obs`` through the running statistics of the module's ``obs_norm`` collection."""
    initial = normalization.init_stats(obs.shape[-1])
    stats = {name: module.variable(normalization.COLLECTION, name, lambda v=value: v).value for name, value in initial.items()}
    return normalization.normalize(stats, obs)


class SpikingActor(nn.Module):
    """Spiking actor network: 36 -> IF(hidden) -> IF(hidden) -> 3 non-spiking integrators."""

    hidden: int = 256
    timesteps: int = 5
    action_size: int = 3
    reset: str = "zero"
    precision: str | None = None  # of the matmuls (dense_layer); None: JAX's default (see TrainConfig.network_precision)
    time_loop: str = "unroll"  # 'unroll': a traced copy per timestep (XLA fuses them); 'scan': one body
    obs_norm: bool = False  # normalise obs by the running statistics in the 'obs_norm' collection

    @nn.compact
    def __call__(self, obs: jax.Array, neuron: NeuronParams, return_spikes: bool = False):
        dense = dense_layer(self.precision)
        unroll = self.time_loop == "unroll"
        x = two_neuron_encode(_normalized_input(self, obs) if self.obs_norm else obs)
        current1 = dense(self.hidden, name="fc1")(x)
        current1 = jnp.broadcast_to(current1, (self.timesteps,) + current1.shape)
        spikes1 = integrate_and_fire(current1, neuron, self.reset, unroll)  # (T, ..., hidden)
        spikes2 = integrate_and_fire(dense(self.hidden, name="fc2")(spikes1), neuron, self.reset, unroll)
        output_current = dense(self.action_size, name="fc3")(spikes2)  # (T, ..., 3)
        membrane = jnp.sum(output_current, axis=0)  # integrators: no decay, no reset
        action = jnp.tanh(membrane / self.timesteps)
        if return_spikes:
            return action, {"spikes1": spikes1, "spikes2": spikes2, "output_membrane": jnp.cumsum(output_current, 0)}
        return action


class MLPActor(nn.Module):
    """Non-spiking baseline of the same size: 36 -> ReLU(hidden) -> ReLU(hidden) -> tanh(3)."""

    hidden: int = 256
    action_size: int = 3
    precision: str | None = None
    obs_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array, neuron: NeuronParams | None = None, return_spikes: bool = False):
        dense = dense_layer(self.precision)
        x = two_neuron_encode(_normalized_input(self, obs) if self.obs_norm else obs)
        x = nn.relu(dense(self.hidden, name="fc1")(x))
        hidden2 = nn.relu(dense(self.hidden, name="fc2")(x))
        action = jnp.tanh(dense(self.action_size, name="fc3")(hidden2))
        if return_spikes:
            return action, {"activations1": x, "activations2": hidden2}
        return action


class Critic(nn.Module):
    """One Q network over the 36 encoded state values and the 3 actions (39 inputs).

    Hidden layers of ``widths`` units (empty: two of ``hidden``), each optionally followed
    by layer norm before its ReLU. With ``atoms`` > 0 it returns (..., atoms) logits of a
    categorical value distribution (snntd3_jax.learner.distributional) instead of the value (...).
    """

    hidden: int = 256
    precision: str | None = None
    widths: tuple[int, ...] = ()
    layer_norm: bool = False
    atoms: int = 0

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        dense = dense_layer(self.precision)
        x = jnp.concatenate([two_neuron_encode(obs), action], axis=-1)
        for width in self.widths or (self.hidden, self.hidden):
            x = dense(width)(x)
            if self.layer_norm:
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
        if self.atoms:
            return dense(self.atoms)(x)
        return dense(1)(x)[..., 0]


class TwinCritic(nn.Module):
    """The twin critics of TD3: returns (q1, q2), each (...), or each (..., atoms) logits."""

    hidden: int = 256
    precision: str | None = None
    widths: tuple[int, ...] = ()
    layer_norm: bool = False
    atoms: int = 0

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array):
        make = lambda name: Critic(self.hidden, self.precision, self.widths, self.layer_norm, self.atoms, name=name)  # noqa: E731
        return make("q1")(obs, action), make("q2")(obs, action)


def make_actor(kind: str, hidden: int = 256, timesteps: int = 5, reset: str = "zero",
               precision: str | None = None, time_loop: str = "unroll", obs_norm: bool = False) -> nn.Module:
    """The actor named by ``kind``: ``"snn"`` (spiking) or ``"mlp"`` (baseline).

    ``obs_norm`` gives it an ``obs_norm`` variable collection (snntd3_jax.learner.normalization).
    """
    if kind == "snn":
        return SpikingActor(hidden=hidden, timesteps=timesteps, reset=reset, precision=precision,
                            time_loop=time_loop, obs_norm=obs_norm)
    if kind == "mlp":
        return MLPActor(hidden=hidden, precision=precision, obs_norm=obs_norm)
    raise ValueError(f"actor must be 'snn' or 'mlp', got {kind!r}")
