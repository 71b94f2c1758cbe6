"""Spiking primitives: the surrogate spike and integrate-and-fire dynamics (the encoder: encoding.py).

The spike is a Heaviside step forward and, backward, the fast-sigmoid (SuperSpike) derivative
``1 / (beta * |v - threshold| + 1)^2`` (Zenke & Ganguli, Neural Computation 2018), through
``jax.custom_vjp``. ``threshold``, ``beta`` and the leak factor are ordinary (traceable)
arrays, so that a scan can ``vmap`` over them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

RESET_MODES = ("zero", "subtract")


@struct.dataclass
class NeuronParams:
    """Integrate-and-fire parameters; every field may be a traced scalar."""

    threshold: jax.Array  # () firing threshold of the membrane potential
    surrogate_beta: jax.Array  # () steepness of the fast-sigmoid surrogate
    leak: jax.Array  # () membrane decay per timestep: 1.0 = IF (no leak), < 1 = leaky IF

    @classmethod
    def default(cls) -> "NeuronParams":
        return cls(threshold=jnp.float32(1.0), surrogate_beta=jnp.float32(100.0), leak=jnp.float32(1.0))


@jax.custom_vjp
def spike(excess: jax.Array, beta: jax.Array) -> jax.Array:
    """Heaviside step of ``excess = v - threshold``: 1.0 where excess >= 0, else 0.0."""
    return (excess >= 0).astype(excess.dtype)


def _spike_fwd(excess, beta):
    return spike(excess, beta), (excess, beta)


def _spike_bwd(residual, grad):
    excess, beta = residual
    surrogate = 1.0 / (beta * jnp.abs(excess) + 1.0) ** 2
    return grad * surrogate, jnp.zeros_like(beta)


spike.defvjp(_spike_fwd, _spike_bwd)


def surrogate_derivative(excess: jax.Array, beta: jax.Array) -> jax.Array:
    """The surrogate d spike / d v, written out for tests and documentation."""
    return 1.0 / (beta * jnp.abs(excess) + 1.0) ** 2


def if_step(membrane, current, neuron: NeuronParams, reset: str = "zero"):
    """One timestep of an (optionally leaky) integrate-and-fire layer.

    Returns (membrane after reset, spikes). The membrane integrates the input current, a
    spike fires where it reaches the threshold, and the spiking neurons reset: to zero
    (``reset="zero"``) or by subtracting the threshold (``reset="subtract"``).
    """
    membrane = neuron.leak * membrane + current
    spikes = spike(membrane - neuron.threshold, neuron.surrogate_beta)
    if reset == "zero":
        membrane = membrane * (1.0 - spikes)
    elif reset == "subtract":
        membrane = membrane - spikes * neuron.threshold
    else:
        raise ValueError(f"reset must be one of {RESET_MODES}, got {reset!r}")
    return membrane, spikes


def integrate_and_fire(
    currents: jax.Array, neuron: NeuronParams, reset: str = "zero", unroll: bool = True
) -> jax.Array:
    """Spike trains (T, ...) of a layer driven by input currents (T, ...), via ``lax.scan``.

    ``unroll`` unrolls the (short) time loop so that XLA can fuse the timesteps.
    """

    def body(membrane, current):
        return if_step(membrane, current, neuron, reset)

    _, spikes = jax.lax.scan(body, jnp.zeros_like(currents[0]), currents, unroll=unroll)
    return spikes
