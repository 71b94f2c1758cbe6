"""The 4-device check behind tests/test_sharding.py, run in its own process.

XLA_FLAGS=--xla_force_host_platform_device_count=4 must be set before JAX starts, so the
test runs this script in a subprocess. It trains a tiny config for two chunks on one device
and, with the same seed and total envs, sharded over 4 devices; then a 4-member vmapped
sweep chunk unsharded and with one member per device. Prints one JSON line.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from conftest import tiny_config  # noqa: E402  (also sets the float32 matmul precision)

from snntd3_jax import sharding  # noqa: E402
from snntd3_jax.sweep import stack_hyperparams  # noqa: E402
from snntd3_jax.trainer import make_train  # noqa: E402

CHUNKS = 2


def max_difference(a, b) -> float:
    diffs = jax.tree.map(lambda x, y: float(np.max(np.abs(np.asarray(x) - np.asarray(y)))), a, b)
    return max(jax.tree.leaves(diffs))


def allclose(a, b) -> bool:
    same = jax.tree.map(lambda x, y: bool(np.allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)), a, b)
    return all(jax.tree.leaves(same))


def sharded_over(x, devices: int) -> bool:
    spec = tuple(x.sharding.spec)
    return len(x.sharding.device_set) == devices and spec[:1] == (sharding.DATA_AXIS,) and not x.sharding.is_fully_replicated


def data_parallel() -> dict:
    config = tiny_config(num_envs=8, buffer_size=256)
    trainer = make_train(config)
    hp = config.hyperparams()
    key = jax.random.PRNGKey(config.seed)

    single = jax.jit(trainer.init)(key, hp)
    chunk = jax.jit(trainer.chunk)
    for _ in range(CHUNKS):
        single, single_metrics = chunk(single, hp)

    mesh = sharding.make_mesh(4)
    shardings = sharding.state_shardings(jax.eval_shape(trainer.init, key, hp), mesh, config.num_envs, config.buffer_capacity)
    init, _ = sharding.compile_sharded_init(trainer, key, hp, shardings)
    state = init(key, hp)
    placed = sharding.shard_state(jax.jit(trainer.init)(key, hp), shardings)  # the resume path
    init_equal = allclose(jax.device_get(state), jax.device_get(placed)) and sharded_over(placed.env_state.obs, 4)
    chunk_4, _ = sharding.compile_sharded_chunk(trainer, state, hp, shardings)
    for _ in range(CHUNKS):
        state, metrics = chunk_4(state, hp)

    params = lambda s: (s.learner.actor_params, s.learner.critic_params)  # noqa: E731
    return {
        "params_allclose": allclose(params(single), params(state)),
        "max_param_diff": max_difference(params(single), params(state)),
        "critic_loss": [float(single_metrics.critic_loss), float(metrics.critic_loss)],
        "learned": bool(single_metrics.critic_loss != 0),
        "env_obs_sharded": sharded_over(state.env_state.obs, 4),
        "buffer_obs_sharded": sharded_over(state.buffer.data.obs, 4),
        "env_obs_spec": str(state.env_state.obs.sharding.spec),
        "actor_replicated": all(x.sharding.is_fully_replicated for x in jax.tree.leaves(state.learner.actor_params)),
        "shard_state_equal": init_equal,
        "env_steps_equal": int(single.env_steps) == int(state.env_steps),
    }


def members_per_device() -> dict:
    configs = [tiny_config(seed=s, actor_lr=lr) for s, lr in ((0, 1e-3), (1, 1e-3), (0, 3e-4), (1, 3e-4))]
    trainer = make_train(configs[0])
    hp = stack_hyperparams(configs)
    keys = jnp.stack([jax.random.PRNGKey(c.seed) for c in configs])
    init = jax.jit(jax.vmap(trainer.init))
    chunk = jax.jit(jax.vmap(trainer.chunk))

    single = init(keys, hp)
    for _ in range(CHUNKS):
        single, _ = chunk(single, hp)

    mesh = sharding.make_mesh(4)
    state, hp_4 = sharding.shard_members(init(keys, hp), mesh), sharding.shard_members(hp, mesh)
    for _ in range(CHUNKS):
        state, _ = chunk(state, hp_4)
    params = lambda s: (s.learner.actor_params, s.learner.critic_params)  # noqa: E731
    return {
        "members_allclose": allclose(params(single), params(state)),
        "members_max_diff": max_difference(params(single), params(state)),
        "members_sharded": sharded_over(jax.tree.leaves(state.learner.actor_params)[0], 4),
    }


def main() -> None:
    result = {"devices": jax.device_count(), **data_parallel(), **members_per_device()}
    print("RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
