"""Training on several devices: one SPMD program over a one-axis device mesh.

The training state is placed with per-leaf shardings and the same ``trainer.chunk`` is
compiled with them; XLA partitions the program. Every leaf of ``env_state`` (leading axis
``num_envs``) is split over the mesh axis ``'data'``, so each device steps its share of the
envs; the learner, the key and the counters are replicated. The replay buffer is either
replicated (``buffer="replicated"``, the default) or split over ``'data'`` along its
capacity (``buffer="sharded"``). Random numbers do not depend on the sharding
(``jax_threefry_partitionable``, on by default in JAX >= 0.5), so a run on N devices follows
the single-device run with the same seed and total envs up to float summation order.

What XLA makes of the current buffer code (``buffer_add`` writes ``num_envs`` rows at a
dynamic position, ``buffer_sample`` gathers random rows), read from the compiled HLO:

- replicated buffer: each iteration all-gathers the ``num_envs`` new transitions (small);
  sampling is local; every device runs the whole update on the whole batch (no gradient
  communication, no update speed-up);
- sharded buffer: each iteration all-gathers the *whole* buffer for the dynamic-position
  write (it does not line up with the envs' shards), and each sampled batch is a masked
  gather plus an all-reduce; so it saves no memory and costs a full-buffer all-gather per
  iteration. Kept as the other layout one would try, and for comparison.

Data-parallel updates (each device takes ``batch_size / N`` of the batch and the gradients
are all-reduced, i.e. averaged as the gradient of the global batch mean) need one
``jax.lax.with_sharding_constraint(batch, batch_sharding(mesh))`` on the sampled batch
inside the update (docs/multi_gpu.md).

A sweep may instead put one member per device (``shard_members``): the vmapped chunk of
``snntd3_jax.training.sweep`` with the member axis split over the mesh, no communication at all.

Multi-host: call ``initialize_distributed()`` first thing in every process; the mesh then
spans ``jax.devices()`` of all processes (docs/multi_gpu.md).
"""

from __future__ import annotations

import os
import time
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

DATA_AXIS = "data"


def initialize_distributed() -> bool:
    """Starts multi-process JAX where a multi-host launch is detected; returns whether it did.

    Either the explicit variables ``JAX_COORDINATOR_ADDRESS`` (``host:port`` of process 0),
    ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` are set in every process, or a Slurm
    (``SLURM_JOB_ID``, ``SLURM_NTASKS`` > 1, ...) or Open MPI (``mpirun``: ``OMPI_MCA_orte_hnp_uri``)
    launch is detected, and ``jax.distributed.initialize`` reads the rest from it. Otherwise
    (a single process) nothing happens. Must run before any JAX computation.
    """
    if jax.distributed.is_initialized():
        return True
    address = os.environ.get("JAX_COORDINATOR_ADDRESS")
    if address:
        missing = [v for v in ("JAX_NUM_PROCESSES", "JAX_PROCESS_ID") if not os.environ.get(v)]
        if missing:
            raise ValueError(f"JAX_COORDINATOR_ADDRESS is set but {' and '.join(missing)} not: set all three in every process")
        jax.distributed.initialize(
            coordinator_address=address,
            num_processes=int(os.environ["JAX_NUM_PROCESSES"]),
            process_id=int(os.environ["JAX_PROCESS_ID"]),
        )
        return True
    slurm = "SLURM_JOB_ID" in os.environ and int(os.environ.get("SLURM_NTASKS", "1")) > 1
    mpi = "OMPI_MCA_orte_hnp_uri" in os.environ and int(os.environ.get("OMPI_COMM_WORLD_SIZE", "1")) > 1
    if slurm or mpi:
        jax.distributed.initialize()
        return True
    return False


def make_mesh(devices: int | None = None) -> Mesh:
    """A one-axis mesh (``'data'``) over the first ``devices`` devices (default: all of them).

    With several processes the devices are those of all processes (``jax.devices()``); on one
    host that is all local devices.
    """
    available = jax.devices()
    count = len(available) if devices is None else devices
    if count < 1:
        raise ValueError(f"--devices must be >= 1, got {count}")
    if count > len(available):
        raise ValueError(f"asked for {count} devices but only {len(available)} exist ({available[0].platform})")
    return Mesh(np.asarray(available[:count]), (DATA_AXIS,))


def _split_leading(tree, size: int, mesh: Mesh, what: str):
    """Shardings that split the leading axis of every leaf of ``tree`` (all of size ``size``)."""
    devices = mesh.devices.size
    if size % devices:
        raise ValueError(f"{what} ({size}) must be divisible by the number of devices ({devices})")

    def one(x):
        if np.ndim(x) < 1 or np.shape(x)[0] != size:
            raise ValueError(f"a leaf of {what} has shape {np.shape(x)}, expected a leading axis of {size}")
        return NamedSharding(mesh, P(DATA_AXIS))

    return jax.tree.map(one, tree)


BUFFER_PLACEMENTS = ("replicated", "sharded")


def state_shardings(state, mesh: Mesh, num_envs: int, capacity: int, buffer: str = "replicated"):
    """NamedShardings for a ``TrainState`` (arrays or ``jax.ShapeDtypeStruct``s).

    ``env_state`` splits its leading axis (``num_envs``) over ``'data'``; ``buffer.data``
    splits its leading axis (``capacity``) too with ``buffer="sharded"``; everything else
    (learner, buffer position and size, key, counters) is replicated. Raises a one-line
    ValueError when ``num_envs`` (or, sharded, ``capacity``) is not a multiple of the
    device count.
    """
    if buffer not in BUFFER_PLACEMENTS:
        raise ValueError(f"buffer placement must be one of {BUFFER_PLACEMENTS}, got {buffer!r}")
    shardings = jax.tree.map(lambda _: replicated(mesh), state)
    shardings = shardings.replace(env_state=_split_leading(state.env_state, num_envs, mesh, "num_envs"))
    if buffer == "sharded":
        data = _split_leading(state.buffer.data, capacity, mesh, "the replay buffer capacity")
        shardings = shardings.replace(buffer=shardings.buffer.replace(data=data))
    return shardings


def batch_sharding(mesh: Mesh) -> NamedSharding:
    """The sharding of a replayed batch for data-parallel updates (leading axis over ``'data'``)."""
    return NamedSharding(mesh, P(DATA_AXIS))


def member_shardings(batched_state, mesh: Mesh):
    """NamedShardings that split the leading (member) axis of every leaf over ``'data'``."""
    leaves = jax.tree.leaves(batched_state)
    members = np.shape(leaves[0])[0]
    return _split_leading(batched_state, members, mesh, "the number of sweep members")


def shard_state(state, shardings):
    """``state`` placed as ``shardings`` says (``jax.device_put`` per leaf).

    With several processes every process must hold the same full ``state`` on the host
    (leaves already placed as ``shardings`` are kept); each then places its own shards.
    """
    if jax.process_count() == 1:
        return jax.device_put(state, shardings)

    def place(x, sharding):
        if isinstance(x, jax.Array) and x.sharding.is_equivalent_to(sharding, x.ndim):
            return x  # already placed, e.g. restored by orbax with the sharded state as template
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])

    return jax.tree.map(place, state, shardings)


def shard_members(batched_state, mesh: Mesh):
    """A sweep's vmapped state (or hyperparameters) with its member axis split over devices."""
    return shard_state(batched_state, member_shardings(batched_state, mesh))


def replicated(mesh: Mesh) -> NamedSharding:
    """The same whole array on every device of ``mesh``."""
    return NamedSharding(mesh, P())


def compile_sharded_init(trainer, key, hp, shardings):
    """AOT-compiles ``trainer.init`` so that it writes the state directly with ``shardings``.

    Works with several processes too (no host-side copy of the state). Returns (compiled, seconds).
    """
    mesh = _mesh_of(shardings)
    start = time.perf_counter()
    compiled = (
        jax.jit(trainer.init, in_shardings=(replicated(mesh), replicated(mesh)), out_shardings=shardings)
        .lower(key, hp)
        .compile()
    )
    return compiled, time.perf_counter() - start


def compile_sharded_chunk(trainer, state, hp, shardings):
    """AOT-compiles ``trainer.chunk`` over the mesh, donating the state; returns (compiled, seconds).

    The state goes in and comes out with ``shardings``; the hyperparameters and the chunk's
    metrics are replicated. ``state`` may be arrays or ``jax.ShapeDtypeStruct``s.
    """
    mesh = _mesh_of(shardings)
    start = time.perf_counter()
    compiled = (
        jax.jit(
            trainer.chunk,
            in_shardings=(shardings, replicated(mesh)),
            out_shardings=(shardings, replicated(mesh)),
            donate_argnums=(0,),
        )
        .lower(state, hp)
        .compile()
    )
    return compiled, time.perf_counter() - start


def compile_member_chunk(trainer, batched_state, hp, mesh: Mesh):
    """AOT-compiles the sweep's ``vmap(trainer.chunk)`` with one member per device (donating).

    ``batched_state`` and ``hp`` carry a leading member axis, a multiple of the device
    count. Returns (compiled, seconds).
    """
    state_sh, hp_sh = member_shardings(batched_state, mesh), member_shardings(hp, mesh)
    start = time.perf_counter()
    compiled = (
        jax.jit(jax.vmap(trainer.chunk), in_shardings=(state_sh, hp_sh), out_shardings=(state_sh, batch_sharding(mesh)),
                donate_argnums=(0,))
        .lower(batched_state, hp)
        .compile()
    )
    return compiled, time.perf_counter() - start


def _mesh_of(shardings) -> Mesh:
    return jax.tree.leaves(shardings, is_leaf=lambda x: isinstance(x, NamedSharding))[0].mesh


def describe(state: Any) -> dict[str, str]:
    """A few leaves' shardings, for logs: {name: 'spec on N devices'}."""
    out = {}
    for name, x in (("env_state.obs", state.env_state.obs), ("buffer.data.obs", state.buffer.data.obs),
                    ("learner.actor_params", jax.tree.leaves(state.learner.actor_params)[0])):
        spec = getattr(x.sharding, "spec", None)
        out[name] = f"{spec} on {len(x.sharding.device_set)} devices"
    return out


__all__ = [
    "BUFFER_PLACEMENTS", "DATA_AXIS", "batch_sharding", "compile_member_chunk", "compile_sharded_chunk",
    "compile_sharded_init", "describe", "initialize_distributed", "make_mesh", "member_shardings", "replicated",
    "shard_members", "shard_state", "state_shardings",
]
