"""Whether a run can fit its device, known before anything compiles.

The training state's size is exact and cheap to get: ``jax.eval_shape`` traces the init
program without running or compiling it (about 0.2 s on a CPU), so the replay buffer, the
envs, the networks and their optimiser states are counted as they will be allocated. An
evaluation adds ``eval_episodes`` envs of the same size each. Together they are a lower
bound of what the run needs (XLA's temporaries come on top), so a run refused here could
never have fitted; a run that passes may still find too little memory once compiled.
"""

from __future__ import annotations

import dataclasses
import functools
import os

import jax

from snntd3_jax.config import HyperConfig, RunConfig, TrainConfig


def _shape_part(config: TrainConfig) -> TrainConfig:
    """The config with the fields that change no array's shape reset (the hyperparameters and
    the host loop's), so that configs that differ only in those share one trace."""
    return dataclasses.replace(config, hyper=HyperConfig(), run=RunConfig())


@functools.lru_cache(maxsize=64)
def _state_bytes(config: TrainConfig) -> dict[str, int]:
    """Bytes of the training state of ``config`` by part: replay buffer, networks (with targets and
    optimiser states), envs, and the rest (keys, counters)."""
    from snntd3_jax.training.trainer import make_train

    state = jax.eval_shape(make_train(config).init, jax.random.PRNGKey(0), config.hyperparams())
    size = lambda tree: sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(tree))  # noqa: E731
    parts = {"replay buffer": size(state.buffer), "networks": size(state.learner), "envs": size(state.env_state)}
    parts["rest"] = size(state) - sum(parts.values())
    return parts


def needed_bytes(config: TrainConfig, members: int = 1) -> dict[str, int]:
    """A lower bound of the device bytes a run of ``config`` needs (``members`` vmapped copies of
    it for a sweep), by part: its training state's and an evaluation's envs."""
    parts = dict(_state_bytes(_shape_part(config)))
    parts["evaluation envs"] = int(parts["envs"] / config.env.num_envs * config.program.eval_episodes)
    return {name: members * size for name, size in parts.items()}


def device_bytes() -> int | None:
    """The memory of the first device: an accelerator's limit, or the host's physical memory."""
    stats = jax.devices()[0].memory_stats() or {}
    if "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, AttributeError):
        return None


def memory_problem(config: TrainConfig, devices: int = 1, members: int = 1) -> str | None:
    """Why a run of ``config`` over ``devices`` devices cannot fit them (one line), or None."""
    available = device_bytes()
    if available is None:
        return None
    parts = needed_bytes(config, members)
    need = sum(parts.values()) / max(devices, 1)
    if need <= available:
        return None
    gib = lambda n: f"{n / 2**30:,.1f} GiB"  # noqa: E731
    largest = ", ".join(f"{name} {gib(size)}" for name, size in sorted(parts.items(), key=lambda kv: -kv[1])
                        if size >= 0.01 * need)
    share = f" per device over {devices}" if devices > 1 else ""
    whom = f" for {members} members" if members > 1 else ""
    return (f"this run needs at least {gib(need)}{share}{whom} ({largest}) but the device has {gib(available)}; "
            "use fewer envs, a smaller buffer or network, or fewer evaluation episodes")


__all__ = ["device_bytes", "memory_problem", "needed_bytes"]
