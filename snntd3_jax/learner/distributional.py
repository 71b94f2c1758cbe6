"""A categorical (C51) value distribution for the critics.

A distributional critic outputs logits over ``atoms`` fixed return values spread evenly on
``[v_min, v_max]`` (Bellemare, Dabney and Munos, "A Distributional Perspective on
Reinforcement Learning", ICML 2017); FastTD3 uses such a critic with 101 atoms. Its value is
the expectation of that distribution. The TD target is the distribution of
``r + discount * Z'``, projected back onto the atoms: each shifted atom's probability is split
between the two atoms either side of it in proportion to how near it lies (a triangular
kernel of one atom's width), after clipping to the support. That projection keeps the total
probability, and it keeps the mean wherever nothing was clipped.

All functions are pure and work on any leading batch shape.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def support(atoms: int, v_min: float, v_max: float) -> jax.Array:
    """The ``atoms`` return values, evenly spaced from ``v_min`` to ``v_max``."""
    return jnp.linspace(v_min, v_max, atoms, dtype=jnp.float32)


def expected_value(logits: jax.Array, values: jax.Array) -> jax.Array:
    """The mean of the distribution ``softmax(logits)`` over ``values``: (..., atoms) -> (...)."""
    return jnp.sum(jax.nn.softmax(logits, axis=-1) * values, axis=-1)


def project(probs: jax.Array, reward: jax.Array, discount: jax.Array, values: jax.Array) -> jax.Array:
    """The distribution of ``reward + discount * Z`` on ``values``, where Z ~ ``probs`` on ``values``.

    ``probs`` (..., atoms); ``reward`` and ``discount`` (...) (a zero discount at a terminal
    step puts all probability at the reward). Returns (..., atoms), rows summing to 1.
    """
    v_min, v_max = values[0], values[-1]
    width = (v_max - v_min) / (values.shape[-1] - 1)
    shifted = jnp.clip(reward[..., None] + discount[..., None] * values, v_min, v_max)
    position = (shifted - v_min) / width  # (..., atoms) in atom units
    # weight of shifted atom j on atom i: 1 - |position_j - i|, where that is positive
    weights = jnp.clip(1.0 - jnp.abs(position[..., :, None] - jnp.arange(values.shape[-1], dtype=position.dtype)), 0.0, 1.0)
    return jnp.einsum("...j,...ji->...i", probs, weights)


def cross_entropy(target_probs: jax.Array, logits: jax.Array) -> jax.Array:
    """-sum target * log softmax(logits) over the atoms: (..., atoms) -> (...)."""
    return -jnp.sum(target_probs * jax.nn.log_softmax(logits, axis=-1), axis=-1)
