#!/usr/bin/env python3
"""Floating-point work and memory traffic of one training iteration, from XLA's cost analysis.

XLA's ``cost_analysis`` of a compiled program counts a loop body once, whatever its trip
count; the update program is a ``lax.scan`` over ``updates_per_iter / policy_delay`` blocks
(``policy_delay`` critic updates and one actor update each), so its figures are multiplied by
the number of blocks here. The result is the same on any backend (the program is the same);
it gives the compute and memory bound of a scan of N members (benchmarks/pages/scan.md).

    python benchmarks/update_cost.py --members 1 16 64
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp

from snntd3_jax.config import TrainConfig
from snntd3_jax.training.trainer import make_train


def _cost(fn, *args) -> tuple[float, float]:
    analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
    analysis = analysis[0] if isinstance(analysis, list) else analysis
    return float(analysis.get("flops", float("nan"))), float(analysis.get("bytes accessed", float("nan")))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--actor", default="snn", choices=["snn", "mlp"])
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--members", type=int, nargs="+", default=[1, 16, 64])
    args = parser.parse_args()
    jax.config.update("jax_default_matmul_precision", "highest")
    config = TrainConfig.of(actor=args.actor, num_envs=args.num_envs)
    trainer = make_train(config)
    hp, key = config.hyperparams(), jax.random.PRNGKey(0)
    state = jax.eval_shape(trainer.init, key, hp)
    blocks = config.td3.updates_per_iter // config.td3.policy_delay
    flops, traffic = _cost(lambda s, k: trainer.td3.update(s.learner, s.buffer, k, hp, config.td3.updates_per_iter), state, key)
    update = (flops * blocks, traffic * blocks)
    act = _cost(lambda s: trainer.td3.act(s.learner.actor_params, s.env_state.obs, hp), state)
    step = _cost(lambda s: jax.vmap(trainer.env.step)(s.env_state, jnp.zeros((config.env.num_envs, 3))), state)
    print(f"{args.actor} actor, {config.env.num_envs} envs, {config.td3.updates_per_iter} updates of batch {config.td3.batch_size} per iteration")
    for name, (f, b) in (("updates", update), ("acting", act), ("env step", step)):
        print(f"  {name:<9} {f / 1e9:8.3f} GFLOP {b / 1e9:8.3f} GB")
    total = update[0] + act[0] + step[0]
    print(f"  total     {total / 1e9:8.3f} GFLOP per iteration")
    for m in args.members:
        print(f"  {m:>3} members: {m * total / 1e9:8.1f} GFLOP, {m * (update[1] + act[1] + step[1]) / 1e9:6.1f} GB per iteration")


if __name__ == "__main__":
    main()
