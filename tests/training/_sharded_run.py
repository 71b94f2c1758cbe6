"""The 4-device check behind tests/training/test_sharding.py, run in its own process.

XLA_FLAGS=--xla_force_host_platform_device_count=4 must be set before JAX starts, so the test
runs this module in a subprocess (``python -m tests.training._sharded_run``). With the same seed
and total envs it trains a tiny config for two chunks on one device and on 4 devices (replay
buffer replicated, and sharded; data-parallel updates), each placement compiled by
``compile_programs``; then a 4-member vmapped sweep for two chunks unsharded and with one
member per device. Prints one line: ``RESULT {json}``.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from snntd3_jax.training import sharding
from snntd3_jax.training.programs import DeviceMesh, OneDevice, SweepMembers, compile_programs
from snntd3_jax.training.sweep import member_keys, stack_hyperparams
from snntd3_jax.training.trainer import make_train
from tests.helpers import tiny_config

CHUNKS = 2
DEVICES = 4


def params(state):
    return state.learner.actor_params, state.learner.critic_params


def max_difference(a, b) -> float:
    return max(jax.tree.leaves(jax.tree.map(lambda x, y: float(np.max(np.abs(np.asarray(x) - np.asarray(y)))), a, b)))


def allclose(a, b) -> bool:
    close = jax.tree.map(lambda x, y: bool(np.allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)), a, b)
    return all(jax.tree.leaves(close))


def split_over_devices(x) -> bool:
    """Leading axis over 'data' on all 4 devices, each holding a different part."""
    s = x.sharding
    return len(s.device_set) == DEVICES and tuple(s.spec)[:1] == (sharding.DATA_AXIS,) and not s.is_fully_replicated


def replicated_over_devices(x) -> bool:
    return len(x.sharding.device_set) == DEVICES and x.sharding.is_fully_replicated


def run(compiled, state, hp):
    for _ in range(CHUNKS):
        state, metrics = compiled(state, hp)
    return state, metrics


def main() -> None:
    jax.config.update("jax_default_matmul_precision", "highest")  # as tests/conftest.py sets it
    mesh = sharding.make_mesh(DEVICES)

    # One training run: one device against 4 (same seed, same 8 envs in all).
    config = tiny_config(num_envs=8, buffer_size=256)
    trainer = make_train(config)
    hp = config.hyperparams()
    key = jax.random.PRNGKey(config.run.seed)

    # A 4-member sweep (two seeds x two actor learning rates): vmapped, then one member per device.
    members = [tiny_config(seed=s, actor_lr=lr) for lr in (1e-3, 3e-4) for s in (0, 1)]
    sweep_trainer = make_train(members[0])
    sweep_hp, sweep_keys = stack_hyperparams(members), member_keys(members)

    # What train.py --devices runs is "data_parallel": the envs split and each replayed batch
    # split over the devices (gradients all-reduced). The MJX chunk takes ~20 s to compile on a
    # CPU: the six placements compile two at a time.
    placements = {
        "single": (trainer, OneDevice(), key, hp),
        "replicated": (trainer, DeviceMesh(mesh, data_parallel=False), key, hp),
        "sharded": (trainer, DeviceMesh(mesh, buffer="sharded", data_parallel=False), key, hp),
        "data_parallel": (trainer, DeviceMesh(mesh), key, hp),
        "sweep": (sweep_trainer, SweepMembers(len(members)), sweep_keys, sweep_hp),
        "sweep_members": (sweep_trainer, SweepMembers(len(members), mesh), sweep_keys, sweep_hp),
    }
    with ThreadPoolExecutor(2) as pool:
        futures = {name: pool.submit(compile_programs, tr, placement, key=k, hp=h)
                   for name, (tr, placement, k, h) in placements.items()}
        compiled = {name: future.result() for name, future in futures.items()}
    fresh_on_host = jax.device_get(compiled["single"].init(key, hp))  # the chunks donate their input: keep a copy

    result: dict = {"devices": jax.device_count()}
    odd = tiny_config(num_envs=6, buffer_size=240)  # the capacity is a multiple of num_envs: one check covers both
    try:
        compile_programs(make_train(odd), DeviceMesh(mesh, buffer="sharded"), key=key, hp=odd.hyperparams())
        result["indivisible_error"] = None
    except ValueError as err:
        result["indivisible_error"] = str(err)
    single, single_metrics = run(compiled["single"].chunk, compiled["single"].init(key, hp), hp)
    result["learned"] = bool(single_metrics.critic_loss != 0)
    for placement in (*sharding.BUFFER_PLACEMENTS, "data_parallel"):
        programs = compiled[placement]
        if placement == "sharded":  # the resume path: a host-side state placed where the chunk wants it
            start = programs.place(fresh_on_host)
        else:
            start = programs.init(key, hp)
        state, metrics = run(programs.chunk, start, hp)
        buffer_obs = state.buffer.data.obs
        result[placement] = {
            "params_allclose": allclose(params(single), params(state)),
            "max_param_diff": max_difference(params(single), params(state)),
            "critic_loss": [float(single_metrics.critic_loss), float(metrics.critic_loss)],
            "same_env_steps": int(single.env_steps) == int(state.env_steps),
            "env_obs_spec": str(state.env_state.obs.sharding.spec),
            "env_state_split": all(split_over_devices(x) for x in jax.tree.leaves(state.env_state)),
            "buffer_obs_spec": str(buffer_obs.sharding.spec),
            "buffer_placed": split_over_devices(buffer_obs) if placement == "sharded" else replicated_over_devices(buffer_obs),
            "hlo_all_reduces": programs.chunk.as_text().count("all-reduce("),
            "learner_replicated": all(replicated_over_devices(x) for x in jax.tree.leaves(state.learner)),
        }

    sweep_single, _ = run(compiled["sweep"].chunk, compiled["sweep"].init(sweep_keys, sweep_hp), sweep_hp)
    on_devices = compiled["sweep_members"]
    sweep_state, _ = run(on_devices.chunk, on_devices.init(sweep_keys, sweep_hp), sharding.shard_members(sweep_hp, mesh))
    result["sweep_members"] = {
        "params_allclose": allclose(params(sweep_single), params(sweep_state)),
        "max_param_diff": max_difference(params(sweep_single), params(sweep_state)),
        "members_differ": max_difference(jax.tree.map(lambda x: x[0], params(sweep_single)),
                                         jax.tree.map(lambda x: x[3], params(sweep_single))) > 1e-3,
        "split": all(split_over_devices(x) for x in jax.tree.leaves(sweep_state)),
    }
    print("RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
