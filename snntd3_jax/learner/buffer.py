"""A circular replay buffer that lives on the device, as a pytree of fixed-size arrays.

Rows are written one iteration at a time, ``num_envs`` rows per iteration, so row
``slot * num_envs + env`` holds env ``env``'s transition of iteration ``slot`` (modulo the
capacity). ``buffer_sample_nstep`` reads an env's next steps from that layout.
"""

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
    episode_end: jax.Array | None = None  # (B,) 1.0 where the episode ended here (terminal or time limit); n-step only


@struct.dataclass
class ReplayBuffer:
    data: Transition  # arrays of leading size `capacity`
    position: jax.Array  # () int32, next row to write
    size: jax.Array  # () int32, rows filled


def buffer_init(capacity: int, obs_size: int, action_size: int, episode_ends: bool = False) -> ReplayBuffer:
    """An empty buffer of ``capacity`` rows (with an ``episode_end`` column if ``episode_ends``)."""
    zeros = lambda *shape: jnp.zeros(shape, jnp.float32)  # noqa: E731
    data = Transition(
        obs=zeros(capacity, obs_size),
        action=zeros(capacity, action_size),
        reward=zeros(capacity),
        next_obs=zeros(capacity, obs_size),
        terminal=zeros(capacity),
        episode_end=zeros(capacity) if episode_ends else None,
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


def buffer_sample_nstep(
    buffer: ReplayBuffer, key: jax.Array, batch_size: int, n: int, num_envs: int, gamma: jax.Array
) -> tuple[Transition, jax.Array]:
    """Samples ``batch_size`` n-step transitions; returns (batch, bootstrap discount (B,)).

    The rows are those ``buffer_sample`` draws with the same key. From each, the same env's
    following rows are summed, ``reward = sum_k gamma^k r_k`` over the m <= n steps up to and
    including the first episode end (a termination or the time limit) and up to the newest
    row written; ``next_obs`` is the observation after step m (before any reset) and
    ``terminal`` whether step m terminated. The discount to bootstrap with is ``gamma^m``.
    Needs a buffer with an ``episode_end`` column, written ``num_envs`` rows per iteration.
    """
    data = buffer.data
    if data.episode_end is None:
        raise ValueError("n-step sampling needs a buffer made with episode_ends=True")
    capacity = data.reward.shape[0]
    slots = capacity // num_envs
    index = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    slot, env = index // num_envs, index % num_envs
    newest = (buffer.position // num_envs - 1) % slots  # the slot written last
    after = (newest - slot) % slots  # iterations stored after the sampled one
    reward = jnp.zeros(batch_size, jnp.float32)
    next_obs = data.next_obs[index]
    terminal = data.terminal[index]
    discount = jnp.ones(batch_size, jnp.float32)
    running = jnp.ones(batch_size, bool)  # still inside the episode and the stored data
    for k in range(n):
        row = ((slot + k) % slots) * num_envs + env
        take = running & (k <= after)
        reward = reward + jnp.where(take, discount * data.reward[row], 0.0)
        next_obs = jnp.where(take[:, None], data.next_obs[row], next_obs)
        terminal = jnp.where(take, data.terminal[row], terminal)
        discount = jnp.where(take, discount * gamma, discount)
        running = take & (data.episode_end[row] == 0)
    batch = Transition(obs=data.obs[index], action=data.action[index], reward=reward, next_obs=next_obs,
                       terminal=terminal, episode_end=None)
    return batch, discount
