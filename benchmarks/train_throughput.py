#!/usr/bin/env python3
"""Throughput of the full train step: env steps/s and gradient updates/s, SAN and MLP actor.

For each (actor, number of envs) the default config's programs are compiled as ``train.py``
compiles them (``snntd3_jax.training.programs.compile_programs``: init, chunk and evaluation),
and the chunk (``--iters-per-chunk`` iterations, each one env step in every env and
``updates_per_iter`` TD3 updates of batch ``batch_size``) runs through the product's run
driver: once untimed with the warm-up already over (so every timed iteration learns), then
``--repeats`` timed calls (median). Gradient updates count critic updates; the actor and the
targets are updated on every ``policy_delay``-th of them. All programs are compiled first,
concurrently in threads (XLA releases the GIL), then timed one after another; compile time
per configuration (its three programs) is reported apart.

    python benchmarks/train_throughput.py --envs 256 1024 4096 --actors snn mlp --json tp.json
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax

from benchmarks._tables import fixed, markdown_table, show_and_save, si3
from benchmarks.chunk_timing import ChunkTimer, time_chunks
from snntd3_jax.config import TrainConfig
from snntd3_jax.training import runtime
from snntd3_jax.training.programs import OneDevice, compile_programs
from snntd3_jax.training.trainer import make_train


def _compile(config: TrainConfig, key):
    """The programs of ``config`` on the default device (their ``compile_s``: seconds for all three)."""
    return compile_programs(make_train(config), OneDevice(), key=key, hp=config.hyperparams(), echo=lambda _: None)


ACTOR_NAMES = {"snn": "SAN", "mlp": "MLP"}


def render_markdown(data: dict) -> str:
    """One row per (actor, envs): env steps/s, gradient updates/s, compile time (the JSON of main)."""
    rows = [[ACTOR_NAMES.get(r["actor"], r["actor"]), f"{r['num_envs']:,}", si3(r["env_steps_per_s"]),
             f"{r['updates_per_s']:,.0f}", fixed(r["compile_s"], ".1f", " s")] for r in data["rows"]]
    n = len(data["rows"])
    table = markdown_table(["actor", "envs", "env steps/s", "gradient updates/s", f"compile ({n} at once)"], rows, "lrrrr")
    if data.get("compile_wall_s") is not None:
        table += f"\n\nThe {n} programs compiled concurrently in threads, {data['compile_wall_s']:.1f} s for all {n}."
    return table


def _measure(config: TrainConfig, programs, key, repeats: int) -> dict:
    """One row: the median chunk of ``repeats`` after an untimed one, and what it amounts to per second."""
    hp = config.hyperparams()
    timer = ChunkTimer(repeats, untimed=1)
    time_chunks(programs, programs.init(key, hp), config, hp, timer)
    seconds, iters = timer.median_s, config.program.iters_per_chunk
    flat = config.flat()
    return {
        "actor": config.network.actor,
        "num_envs": config.env.num_envs,
        "chunk_s": seconds,
        "env_steps_per_s": iters * config.env.num_envs / seconds,
        "updates_per_s": iters * config.td3.updates_per_iter / seconds,
        "samples_per_s": iters * config.td3.updates_per_iter * config.td3.batch_size / seconds,
        "compile_s": programs.compile_s,
        "finite": timer.finite,
        "config": {k: flat[k] for k in ("batch_size", "updates_per_iter", "timesteps", "hidden", "iters_per_chunk")},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 1024, 4096])
    parser.add_argument("--actors", nargs="+", default=["snn", "mlp"], choices=["snn", "mlp"])
    parser.add_argument("--iters-per-chunk", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=6, help="configurations compiled at the same time")
    parser.add_argument("--no-compile-cache", action="store_true", help="cold compiles (no persistent cache)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    runtime.configure_for(TrainConfig().program, compilation_cache=not args.no_compile_cache)  # as train.py

    configs = [TrainConfig.of(actor=actor, num_envs=n, iters_per_chunk=args.iters_per_chunk, warmup_steps=0)
               for actor in args.actors for n in args.envs]
    key = jax.random.PRNGKey(0)
    start = time.perf_counter()
    with ThreadPoolExecutor(max(1, args.threads)) as pool:
        compiled = list(pool.map(lambda config: _compile(config, key), configs))
    compile_wall = time.perf_counter() - start
    print(f"compiled {len(configs)} configurations in {compile_wall:.1f}s wall-clock ({args.threads} threads)", flush=True)

    rows = []
    for config in configs:
        rows.append(_measure(config, compiled.pop(0), key, args.repeats))  # pop: free each one's device memory
        print(rows[-1], flush=True)

    device = jax.devices()[0].device_kind
    print(f"\n{device}, {args.iters_per_chunk} iterations per timed chunk, batch {TrainConfig().td3.batch_size}, "
          f"{TrainConfig().td3.updates_per_iter} updates per iteration")
    results = {"device": device, "compile_wall_s": compile_wall, "rows": rows}
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
