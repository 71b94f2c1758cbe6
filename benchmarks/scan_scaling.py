#!/usr/bin/env python3
"""Cost of a vmapped scan against one run: time per chunk for 1, 16 and 64 members.

Each member is a full training run of the default config (256 envs, its own seed, its own
replay buffer); the members of a scan run as one vmapped program, exactly as
``train.py --sweep`` runs them: ``compile_programs(trainer, SweepMembers(n))`` compiles it and
the product's run driver runs its chunks. Timed: the chunk (``iters_per_chunk`` iterations of
acting and 8 updates each), after the warm-up (random actions, no updates) is over, median
of ``--repeats`` calls after one untimed call. The programs for all member counts are
compiled first, concurrently in threads, then timed one after another; compile time (of one
member count's init, chunk and evaluation programs, while the others compiled too) and device
memory per member (state bytes plus XLA's temporaries of the chunk) are reported apart.

    python benchmarks/scan_scaling.py --members 1 16 64 --json scan.json
    python benchmarks/scan_scaling.py --members 1 16 --candidate fast   # a recipe of recipe_probe.py

``--candidate NAME`` takes the members' config from ``train.py`` with that recipe_probe.py
candidate's options (its stopping options play no part here); the options given here beside it
override it.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp

from benchmarks._tables import fixed, markdown_table, show_and_save, si3
from benchmarks.chunk_timing import ChunkTimer, time_chunks
from snntd3_jax.cli import train as train_cli
from snntd3_jax.config import PRESETS, TrainConfig
from snntd3_jax.training import runtime
from snntd3_jax.training.programs import Programs, SweepMembers, compile_programs
from snntd3_jax.training.sweep import stack_hyperparams
from snntd3_jax.training.trainer import make_train


def compile_members(base: TrainConfig, members: int) -> tuple[Programs, jax.Array, object]:
    """The programs of ``members`` seeds of ``base`` as one vmapped program; returns (programs, keys, hp)."""
    configs = [base.replace(seed=s) for s in range(members)]
    hp = stack_hyperparams(configs)
    keys = jnp.stack([jax.random.PRNGKey(c.run.seed) for c in configs])
    programs = compile_programs(make_train(base), SweepMembers(members), key=keys, hp=hp, echo=lambda _: None)
    return programs, keys, hp


def measure(base: TrainConfig, members: int, programs: Programs, keys, hp, repeats: int) -> dict:
    """One row: the median chunk (after the warm-up and one untimed chunk), throughput and memory per member."""
    timer = ChunkTimer(repeats, untimed=1, after_steps=base.td3.warmup_steps)
    finished = time_chunks(programs, programs.init(keys, hp), base, hp, timer)
    state_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(finished.state))
    analysis = programs.chunk.memory_analysis()
    temp = getattr(analysis, "temp_size_in_bytes", 0) if analysis is not None else 0
    seconds, iters = timer.median_s, base.program.iters_per_chunk
    return {
        "members": members,
        "chunk_s": seconds,
        "compile_s": programs.compile_s,
        "env_steps_per_s_total": members * iters * base.env.num_envs / seconds,
        "updates_per_s_total": members * iters * base.td3.updates_per_iter / seconds,
        "memory_per_member_mib": (state_bytes + temp) / members / 2**20,
        "finite": timer.finite,
    }


def candidate_config(name: str) -> TrainConfig:
    """The TrainConfig that ``train.py`` builds from recipe_probe.py's candidate ``name``."""
    from benchmarks.recipe_probe import CANDIDATES

    if name not in CANDIDATES:
        raise SystemExit(f"scan_scaling.py: unknown candidate {name!r}: choose from {', '.join(CANDIDATES)}")
    return train_cli.config_from_args(train_cli.build_parser().parse_args(CANDIDATES[name]))


def base_config(args: argparse.Namespace) -> TrainConfig:
    """The members' shared config: a candidate's (or the defaults), with the options given here on top."""
    # without a candidate: the design's recipe at 256 envs (the defaults until 2026-12), the scans' reference
    base = candidate_config(args.candidate) if args.candidate else TrainConfig.of(**{**PRESETS["design"],
                                                                                      "iters_per_chunk": 50})
    given = {k: getattr(args, k) for k in ("num_envs", "iters_per_chunk", "actor", "warmup_steps", "network_precision")
             if getattr(args, k) is not None}
    return base.replace(**given)


def render_markdown(data: dict) -> str:
    """One row per member count: chunk time, its ratio to one member, throughput, memory, compile."""
    one = next((r["chunk_s"] for r in data["rows"] if r["members"] == 1), None)
    rows = [[str(r["members"]), fixed(r["chunk_s"], ".3f", " s"),
             fixed(r.get("time_vs_one_member", r["chunk_s"] / one if one else None), ".2f"),
             si3(r.get("env_steps_per_s_total")), fixed(_thousands(r.get("updates_per_s_total")), ".1f", "k"),
             fixed(r.get("memory_per_member_mib"), ".0f", " MiB"), None if r.get("compile_s") is None else si3(r["compile_s"]) + " s"]
            for r in data["rows"]]
    config = data.get("config") or {}
    table = markdown_table(["members", f"chunk ({config.get('iters_per_chunk', '?')} iterations)", "time / time(1 member)",
                            "env steps/s, all members", "updates/s, all members", "device memory per member",
                            "compile (programs at once)"], rows, "rrrrrrr")
    return table + (f"\n\nNetworks' matmul precision `{config['network_precision']}`, {config.get('num_envs')} envs, "
                    f"batch {config.get('batch_size')}, {config.get('updates_per_iter')} updates per iteration per member."
                    if "network_precision" in config else "")


def _thousands(x):
    return None if x is None else x / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--members", type=int, nargs="+", default=[1, 16, 64])
    parser.add_argument("--candidate", default=None, metavar="NAME",
                        help="the members' config: this benchmarks/recipe_probe.py candidate's train.py options "
                             "(default: the defaults with 256 envs, chunks of 50 iterations)")
    parser.add_argument("--num-envs", type=int, default=None)
    parser.add_argument("--iters-per-chunk", type=int, default=None)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--actor", default=None, choices=["snn", "mlp"])
    parser.add_argument("--warmup-steps", type=int, default=None)
    parser.add_argument("--network-precision", default=None, choices=["highest", "high", "default"],
                        help="matmul precision of actor and critics ('default': TF32 on a GPU); physics stays 'highest'")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    base = base_config(args)
    runtime.set_triton_gemm(base.program.triton_gemm)  # before the backend starts, as train.py does
    jax.config.update("jax_default_matmul_precision", "highest")
    start = time.perf_counter()
    with ThreadPoolExecutor(len(args.members)) as pool:  # XLA compiles concurrently (GIL released)
        compiled = list(pool.map(lambda m: compile_members(base, m), args.members))
    print(f"compiled {len(args.members)} scans concurrently in {time.perf_counter() - start:.1f}s", flush=True)
    rows = []
    for members in args.members:
        rows.append(measure(base, members, *compiled.pop(0), args.repeats))  # pop: free each one's device memory
        print(rows[-1], flush=True)
    one = rows[0]["chunk_s"] if rows[0]["members"] == 1 else float("nan")
    for r in rows:
        r["time_vs_one_member"] = r["chunk_s"] / one
    print(f"\n{jax.devices()[0].device_kind}, {base.network.actor} actor, {base.env.num_envs} envs per member, "
          f"{base.program.iters_per_chunk} iterations x {base.td3.updates_per_iter} updates per chunk, "
          f"network precision {base.program.network_precision!r}")
    results = {"device": jax.devices()[0].device_kind, "candidate": args.candidate, "config": base.flat(),
               "rows": rows}
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
