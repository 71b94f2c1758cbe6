"""Observation normalisation by a running mean and variance (an option of ``TrainConfig``).

The statistics live in the actor's variables, in a collection ``obs_norm`` beside its
``params`` (``{"mean": (18,), "var": (18,), "count": ()}``), so that the actor normalises
its own input wherever its variables go (evaluation, checkpoints, the exported policy). They
are not learned: the TD3 update zeroes their gradients, and the trainer refreshes them from
each iteration's observations with the parallel-variance update of Chan et al. (1979). The
critics see the same normalised observations (``normalize`` with the actor's statistics).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

COLLECTION = "obs_norm"
STD_FLOOR = 1e-3  # a value seen constant so far (a collision flag) is not blown up by 1 / 0
CLIP = 10.0  # normalised values are clipped to +-CLIP


def init_stats(size: int) -> dict:
    """Statistics before any observation: mean 0, variance 1, count 0."""
    return {"mean": jnp.zeros(size, jnp.float32), "var": jnp.ones(size, jnp.float32), "count": jnp.zeros((), jnp.float32)}


def update_stats(stats: dict, obs: jax.Array) -> dict:
    """The statistics after also seeing ``obs`` (N, size): exact mean and (population) variance."""
    obs = obs.reshape(-1, obs.shape[-1]).astype(jnp.float32)
    n = jnp.float32(obs.shape[0])
    batch_mean = jnp.mean(obs, axis=0)
    batch_var = jnp.var(obs, axis=0)
    count = stats["count"] + n
    delta = batch_mean - stats["mean"]
    mean = stats["mean"] + delta * (n / count)
    # with count 0 the old variance (1) has weight 0
    m2 = stats["var"] * stats["count"] + batch_var * n + delta**2 * stats["count"] * n / count
    return {"mean": mean, "var": m2 / count, "count": count}


def normalize(stats: dict, obs: jax.Array) -> jax.Array:
    """``(obs - mean) / std``, std floored at STD_FLOOR, clipped to +-CLIP."""
    std = jnp.maximum(jnp.sqrt(stats["var"]), STD_FLOOR)
    return jnp.clip((obs - stats["mean"]) / std, -CLIP, CLIP)


def has_stats(variables) -> bool:
    return isinstance(variables, dict) and COLLECTION in variables


def set_stats(variables: dict, stats: dict) -> dict:
    """``variables`` (a flax variables dict) with its ``obs_norm`` collection replaced."""
    return {**variables, COLLECTION: stats}
