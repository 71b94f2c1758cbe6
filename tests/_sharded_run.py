"""The 4-device check behind tests/test_sharding.py, run in its own process.

XLA_FLAGS=--xla_force_host_platform_device_count=4 must be set before JAX starts, so the
test runs this script in a subprocess. With the same seed and total envs it trains a tiny
config for two chunks on one device and on 4 devices (replay buffer replicated, and
sharded); then a 4-member vmapped sweep for two chunks unsharded and with one member per
device. Prints one line: ``RESULT {json}``.
"""

from __future__ import annotations

import json
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax
import jax.numpy as jnp
import numpy as np
from conftest import tiny_config  # also sets the float32 matmul precision

from snntd3_jax.training import sharding
from snntd3_jax.training.sweep import stack_hyperparams
from snntd3_jax.training.trainer import make_train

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
    mesh = sharding.make_mesh(DEVICES)

    # One training run: one device against 4 (same seed, same 8 envs in all).
    config = tiny_config(num_envs=8, buffer_size=256)
    trainer = make_train(config)
    hp = config.hyperparams()
    key = jax.random.PRNGKey(config.seed)
    abstract = jax.eval_shape(trainer.init, key, hp)
    shardings = {
        placement: sharding.state_shardings(abstract, mesh, config.num_envs, config.buffer_capacity, buffer=placement)
        for placement in sharding.BUFFER_PLACEMENTS
    }
    fresh = jax.jit(trainer.init)(key, hp)
    # What train.py --devices runs: as "replicated", plus each replayed batch split over the
    # devices (data-parallel updates, gradients all-reduced), see snntd3_jax.training.driver.
    parallel_trainer = make_train(config)
    parallel_trainer.td3.batch_sharding = sharding.batch_sharding(mesh)

    # A 4-member sweep (two seeds x two actor learning rates): vmapped, then one member per device.
    members = [tiny_config(seed=s, actor_lr=lr) for lr in (1e-3, 3e-4) for s in (0, 1)]
    sweep_trainer = make_train(members[0])
    sweep_hp = stack_hyperparams(members)
    sweep_keys = jnp.stack([jax.random.PRNGKey(c.seed) for c in members])
    sweep_fresh = jax.jit(jax.vmap(sweep_trainer.init))(sweep_keys, sweep_hp)

    # The MJX chunk takes ~20 s to compile on a CPU: compile the five programs two at a time.
    jobs = {
        "single": lambda: jax.jit(trainer.chunk).lower(fresh, hp).compile(),
        "replicated": lambda: sharding.compile_sharded_chunk(trainer, abstract, hp, shardings["replicated"])[0],
        "sharded": lambda: sharding.compile_sharded_chunk(trainer, abstract, hp, shardings["sharded"])[0],
        "data_parallel": lambda: sharding.compile_sharded_chunk(parallel_trainer, abstract, hp, shardings["replicated"])[0],
        "sweep": lambda: jax.jit(jax.vmap(sweep_trainer.chunk)).lower(sweep_fresh, sweep_hp).compile(),
        "sweep_members": lambda: sharding.compile_member_chunk(sweep_trainer, sweep_fresh, sweep_hp, mesh)[0],
    }
    with ThreadPoolExecutor(2) as pool:
        futures = {name: pool.submit(job) for name, job in jobs.items()}
        compiled = {name: future.result() for name, future in futures.items()}

    result: dict = {"devices": jax.device_count()}
    odd = tiny_config(num_envs=6, buffer_size=240)  # the capacity is a multiple of num_envs: one check covers both
    try:
        odd_state = jax.eval_shape(make_train(odd).init, key, odd.hyperparams())
        sharding.state_shardings(odd_state, mesh, odd.num_envs, odd.buffer_capacity, buffer="sharded")
        result["indivisible_error"] = None
    except ValueError as err:
        result["indivisible_error"] = str(err)
    single, single_metrics = run(compiled["single"], fresh, hp)
    result["learned"] = bool(single_metrics.critic_loss != 0)
    for placement in (*sharding.BUFFER_PLACEMENTS, "data_parallel"):
        layout = shardings["replicated" if placement == "data_parallel" else placement]
        if placement == "sharded":  # the resume path: a host-side state placed with device_put
            start = sharding.shard_state(jax.device_get(fresh), layout)
        else:
            start = sharding.compile_sharded_init(trainer, key, hp, layout)[0](key, hp)
        state, metrics = run(compiled[placement], start, hp)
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
            "hlo_all_reduces": compiled[placement].as_text().count("all-reduce("),
            "learner_replicated": all(replicated_over_devices(x) for x in jax.tree.leaves(state.learner)),
        }

    sweep_single, _ = run(compiled["sweep"], sweep_fresh, sweep_hp)
    sweep_state, _ = run(compiled["sweep_members"], sharding.shard_members(sweep_fresh, mesh),
                         sharding.shard_members(sweep_hp, mesh))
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
