"""A circular replay buffer that lives on the device, as a pytree of fixed-size arrays."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Transition:
    """A batch of transitions (leading axis: batch)."""

    obs: jax.Array  # (B, 18)
    action: jax.Array  # (B, 3)
    reward: jax.Array  # (B,)
    next_obs: jax.Array  # (B, 18) before any automatic reset
    terminal: jax.Array  # (B,) 1.0 where the episode terminated (no bootstrap); truncation is 0


@struct.dataclass
class ReplayBuffer:
    data: Transition  # arrays of leading size `capacity`
    position: jax.Array  # () int32, next row to write
    size: jax.Array  # () int32, rows filled


def buffer_init(capacity: int, obs_size: int, action_size: int) -> ReplayBuffer:
    """An empty buffer of ``capacity`` rows."""
    zeros = lambda *shape: jnp.zeros(shape, jnp.float32)  # noqa: E731
    data = Transition(
        obs=zeros(capacity, obs_size),
        action=zeros(capacity, action_size),
        reward=zeros(capacity),
        next_obs=zeros(capacity, obs_size),
        terminal=zeros(capacity),
    )
    return ReplayBuffer(data=data, position=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


def buffer_add(buffer: ReplayBuffer, batch: Transition) -> ReplayBuffer:
    """Writes a batch of n rows at the current position; the capacity must be a multiple of n."""
    capacity = buffer.data.reward.shape[0]
    n = batch.reward.shape[0]
    if capacity % n:
        raise ValueError(f"buffer capacity {capacity} is not a multiple of the batch added ({n})")
    data = jax.tree.map(
        lambda store, new: jax.lax.dynamic_update_slice_in_dim(store, new.astype(store.dtype), buffer.position, 0),
        buffer.data,
        batch,
    )
    return ReplayBuffer(
        data=data,
        position=(buffer.position + n) % capacity,
        size=jnp.minimum(buffer.size + n, capacity),
    )


def buffer_sample(buffer: ReplayBuffer, key: jax.Array, batch_size: int) -> Transition:
    """Uniformly samples ``batch_size`` filled rows (with replacement)."""
    index = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda store: store[index], buffer.data)
