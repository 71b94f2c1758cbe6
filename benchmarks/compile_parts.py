#!/usr/bin/env python3
"""Where the chunk program's cold compile goes: each piece of a training iteration compiled alone.

    python benchmarks/compile_parts.py [--part env_step --part update ...] [--set key=value,...] [--json parts.json]

``train.py``'s cold compile is mostly XLA's compile of the chunk program (compile page). This
compiles, each in a fresh process with an empty persistent cache and the JAX settings that
``train.py`` applies for the config (matmul precision, Triton GEMMs), one piece of the
iteration at the config's sizes:

* ``env_step``: the MJX step of every env (``vmap(env.step)``), the physics alone;
* ``actor``: the actor on every env's observation (the SAN's T time steps);
* ``critic_update``: one TD3 critic update on a replayed batch (twin critics, forward and backward, Adam);
* ``actor_update``: one actor update (policy gradient through the SAN and Q1, Adam, Polyak averaging);
* ``update``: all of an iteration's updates (``updates_per_iter`` critic updates in blocks of ``policy_delay``);
* ``iteration``: one env step in all envs, then the updates (the chunk's scan body);
* ``chunk``: ``iters_per_chunk`` iterations, what ``train.py`` compiles;
* ``evaluate``: the evaluation program; ``init``: the initial state.

Per part: the seconds of tracing and lowering, XLA's compile (wall clock of ``.compile()``), the
size of what XLA is given (operations in the lowered StableHLO, nested bodies included) and of
what it made (fusions and custom calls in the optimised program: on a GPU, the kernels it
generated and the library calls). The state's shapes come from tracing the init program once
before the clock starts.
A process per part, so that XLA's in-process autotuning results of one part are not reused by
the next. The parts overlap (the iteration holds an env step and the updates), so their
compile times are compared with the chunk's, not added up.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

from benchmarks._tables import markdown_table, show_and_save
from benchmarks.compile_time import parse_overrides
from benchmarks.runner import child_environment

DONATED = ("chunk", "iteration")  # parts whose first argument is the training state
PARTS = ("env_step", "actor", "critic_update", "actor_update", "update", "iteration", "chunk", "evaluate", "init")
_OP = re.compile(r"^\s*(?:%\S+(?:, %\S+)*\s*=\s*)?\"?([a-z_]+\.[a-z_.]+)\"?", re.MULTILINE)
_FUSION = re.compile(r"=\s[^\n]*?\bfusion\(")
_CUSTOM_CALL = re.compile(r"=\s[^\n]*?\bcustom-call\(")


def count_ops(stablehlo: str) -> int:
    """Operations in a StableHLO module's text (``stablehlo.add``, ``func.call``, ...; each nested
    body's operations counted where they appear)."""
    return sum(1 for m in _OP.finditer(stablehlo) if not m.group(1).startswith(("func.func", "module")))


def count_kernels(optimized_hlo: str) -> dict[str, int]:
    """Fusions and custom calls (library calls such as cuBLAS GEMMs) in XLA's optimised HLO text:
    on a GPU, each one a kernel that XLA generated or calls."""
    return {"fusions": len(_FUSION.findall(optimized_hlo)), "custom_calls": len(_CUSTOM_CALL.findall(optimized_hlo))}


def part_function(trainer, part: str, key, hp, state):
    """``(function, args)`` for ``part``: a pure function of the trainer and example arguments
    (``state``: the training state's shapes, ``jax.eval_shape(trainer.init, key, hp)``)."""
    import jax

    td3, cfg = trainer.td3, trainer.config
    if part == "init":
        return trainer.init, (key, hp)
    if part == "chunk":
        return trainer.chunk, (state, hp)
    if part == "iteration":
        return trainer.iteration, (state, hp)
    if part == "evaluate":
        return trainer.evaluate, (state.learner.actor_params, key, hp)
    if part == "env_step":
        action = jax.ShapeDtypeStruct((cfg.env.num_envs, trainer.env.action_size), state.env_state.obs.dtype)
        return jax.vmap(trainer.env.step), (state.env_state, action)
    if part == "actor":
        return td3.act, (state.learner.actor_params, state.env_state.obs, hp)
    if part == "update":
        return (lambda learner, buffer, k, h: td3.update(learner, buffer, k, h, cfg.td3.updates_per_iter),
                (state.learner, state.buffer, key, hp))
    if part == "critic_update":
        def critic(learner, buffer, k, h):
            k_batch, k_noise = jax.random.split(k)
            batch, discount = td3.sample(buffer, k_batch, h)
            return td3.critic_update(learner, batch, k_noise, h, discount)
        return critic, (state.learner, state.buffer, key, hp)
    if part == "actor_update":
        def actor(learner, buffer, k, h):
            batch, _ = td3.sample(buffer, k, h)
            return td3.actor_update(learner, batch, h)
        return actor, (state.learner, state.buffer, key, hp)
    raise ValueError(f"unknown part {part!r}: expected one of {', '.join(PARTS)}")


def worker(part: str, overrides: dict, cache_dir: str) -> dict:
    """In the child process: trace, lower and compile ``part`` once, timing each stage."""
    import jax

    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training import runtime
    from snntd3_jax.training.trainer import make_train

    config = TrainConfig.of(**overrides)
    runtime.configure_for(config.program, compilation_cache=cache_dir)
    hp, key = config.hyperparams(), jax.random.PRNGKey(0)
    trainer = make_train(config)
    state = jax.eval_shape(trainer.init, key, hp)  # shapes only: nothing runs before the compile
    start = time.perf_counter()
    fn, args = part_function(trainer, part, key, hp, state)
    donate = (0,) if part in DONATED else ()  # as compile_programs compiles the chunk: the state donated
    lowered = jax.jit(fn, donate_argnums=donate).lower(*args)
    lowered_s = time.perf_counter() - start
    ops = count_ops(lowered.as_text())
    start = time.perf_counter()
    compiled = lowered.compile()
    compile_s = time.perf_counter() - start
    return {"part": part, "trace_lower_s": lowered_s, "xla_compile_s": compile_s, "stablehlo_ops": ops,
            **count_kernels(compiled.as_text()), "device": jax.devices()[0].device_kind, "config": overrides}


def run_part(part: str, overrides: dict, timeout_s: float) -> dict:
    """One part in a fresh process with an empty cache; a failed part is a row with its reason."""
    env = child_environment()  # this checkout first on PYTHONPATH
    with tempfile.TemporaryDirectory(prefix="snntd3_parts_") as cache:
        cmd = [sys.executable, __file__, "--worker", part, "--set-json", json.dumps(overrides), "--cache-dir", cache]
        try:
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return {"part": part, "error": f"no result in {timeout_s:.0f} s"}
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        last = [line for line in proc.stderr.strip().splitlines() if line.strip()]
        return {"part": part, "error": (last[-1][:200] if last else f"exit {proc.returncode}")}
    return json.loads(lines[-1])


def render_markdown(data: dict) -> str:
    chunk = next((r for r in data["rows"] if r.get("part") == "chunk" and "error" not in r), None)
    rows = []
    for r in data["rows"]:
        if "error" in r:
            rows.append([r["part"], "-", None, None, "-", "-", "-", r["error"]])
            continue
        share = f"{r['xla_compile_s'] / chunk['xla_compile_s']:.2f}" if chunk else "-"
        rows.append([r["part"], f"{r['stablehlo_ops']:,}", r.get("fusions"), r.get("custom_calls"),
                     f"{r['trace_lower_s']:.1f}", f"{r['xla_compile_s']:.1f}", share, None])
    return markdown_table(["part", "StableHLO ops", "fusions", "custom calls", "trace + lower s", "XLA compile s",
                           "of the chunk's", "note"], rows, align="lrrrrrrl")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--part", action="append", choices=PARTS, default=None, help="a part (repeatable; default all)")
    parser.add_argument("--set", default="", metavar="key=value,...", help="TrainConfig overrides (default: the defaults)")
    parser.add_argument("--timeout-s", type=float, default=300.0, help="seconds allowed per part's process")
    parser.add_argument("--json", default=None)
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--set-json", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--cache-dir", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker, json.loads(args.set_json), args.cache_dir)), flush=True)
        return {}
    overrides = parse_overrides(args.set)
    rows = []
    for part in args.part or PARTS:
        row = run_part(part, overrides, args.timeout_s)
        rows.append(row)
        shown = row.get("error") or f"{row['xla_compile_s']:.1f} s XLA, {row['stablehlo_ops']:,} ops"
        print(f"[{part}] {shown}", file=sys.stderr, flush=True)
    results = {"rows": rows, "config": overrides, "xla_flags_env": os.environ.get("XLA_FLAGS", "")}
    show_and_save(results, render_markdown, args.json)
    return results


if __name__ == "__main__":
    main()
