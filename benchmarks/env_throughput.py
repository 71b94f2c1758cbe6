#!/usr/bin/env python3
"""Steps per second of the full MJX environment step, against classic MuJoCo on all CPU cores.

The MJX figure is the whole ``Reacher3D.step`` (physics, observation, reward, automatic
reset) vmapped over N envs inside one ``lax.scan`` of ``--steps`` steps, timed over repeated
calls after a warm-up call; compile time is reported apart. The same is measured for the
arm with MuJoCo's default solver options (100 iterations, 50 line-search iterations). The
classic figures are ``mujoco.rollout`` with one thread per CPU core, on the MJX env's own
model (same options and disable flags, so the same work) and on the arm as shipped (with
its touch sensor, which the MJX env skips by default). The accuracy line compares, on
classic MuJoCo, our tuned solver options with MuJoCo's defaults under the same random
torques: the fingertip position gap over a 500-step episode.

    python benchmarks/env_throughput.py --envs 256 4096 65536 --json results.json
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

import envs
from envs import task
from benchmarks._tables import fixed, markdown_table, mega, ratio, show_and_save
from benchmarks.env_options import describe, make_env, parse_options


def default_options_env() -> envs.Reacher3D:
    """The same arm with MuJoCo's default solver options (100 / 50 iterations, warm start on)."""
    return make_env({"iter": "100", "ls": "50", "on": "warmstart"})


def rollout_fn(env: envs.Reacher3D, num_envs: int, steps: int, unroll: int = 1):
    """``(state, key) -> (state, rewards)``: ``steps`` vmapped env steps under random actions in one scan."""
    def rollout(state, key):
        def body(state, t):
            action = jax.random.uniform(jax.random.fold_in(key, t), (num_envs, 3), minval=-1.0, maxval=1.0)
            state = jax.vmap(env.step)(state, action)
            return state, state.reward[0]
        return jax.lax.scan(body, state, jnp.arange(steps), unroll=unroll)
    return rollout


def time_mjx(env: envs.Reacher3D, num_envs: int, steps: int, repeats: int, unroll: int = 1) -> dict:
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    state = jax.jit(jax.vmap(env.reset))(keys)
    jitted = jax.jit(rollout_fn(env, num_envs, steps, unroll), donate_argnums=0)
    start = time.perf_counter()
    compiled = jitted.lower(state, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - start
    state, _ = jax.block_until_ready(jitted(state, jax.random.PRNGKey(1)))  # warm-up, not timed
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        state, _ = jax.block_until_ready(jitted(state, jax.random.PRNGKey(2 + r)))
        times.append(time.perf_counter() - start)
    del compiled
    best = float(np.median(times))
    return {
        "num_envs": num_envs,
        "steps_per_s": num_envs * steps / best,
        "compile_s": compile_s,
        "call_s_median": best,
        "cache_size_after_calls": jitted._cache_size(),
        "finite": bool(jnp.all(jnp.isfinite(state.obs))),
    }


def time_classic(steps: int, batch_per_thread: int, model: mujoco.MjModel | None = None) -> dict:
    model = envs.load_model() if model is None else model
    threads = os.cpu_count() or 1
    datas = [mujoco.MjData(model) for _ in range(threads)]
    nbatch = threads * batch_per_thread
    rng = np.random.default_rng(0)
    state_size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    initial = np.zeros((nbatch, state_size))
    data = mujoco.MjData(model)
    for i in range(nbatch):
        data.qpos[:] = task.start_qpos_from_uniform(rng.random(3), np)
        data.qvel[:] = 0
        mujoco.mj_getState(model, data, initial[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = rng.uniform(-1, 1, (nbatch, steps, model.nu))
    rollout.rollout(model, datas, initial, control, persistent_pool=True)  # warm-up
    times = []
    for _ in range(3):
        start = time.perf_counter()
        rollout.rollout(model, datas, initial, control, persistent_pool=True)
        times.append(time.perf_counter() - start)
    best = float(np.median(times))
    return {"threads": threads, "nbatch": nbatch, "steps_per_s": nbatch * steps / best, "call_s_median": best}


def accuracy_gap(episodes: int = 20, steps: int = 500, tuned: mujoco.MjModel | None = None) -> dict:
    """Fingertip gap (mm) between tuned and MuJoCo's default solver options under the same torques.

    "Default" is the arm with 100 iterations, 50 line-search iterations and warm start on.
    """
    tuned = envs.load_model() if tuned is None else tuned
    default = envs.load_model()
    default.opt.iterations, default.opt.ls_iterations = 100, 50
    default.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    rng = np.random.default_rng(1)
    gaps_max, gaps_mean, contact_steps = [], [], 0
    for _ in range(episodes):
        q0 = task.start_qpos_from_uniform(rng.random(3), np)
        torques = rng.uniform(-1, 1, (steps, 3))
        tips = []
        for model in (tuned, default):
            data = mujoco.MjData(model)
            data.qpos[:] = q0
            trace = []
            for a in torques:
                data.ctrl[:] = a
                mujoco.mj_step(model, data)
                trace.append(task.forward_kinematics(data.qpos.copy(), np)[1])
                if model is tuned:
                    contact_steps += int(data.ncon > 0)
            tips.append(np.array(trace))
        gap = np.linalg.norm(tips[0] - tips[1], axis=1) * 1e3
        gaps_max.append(gap.max())
        gaps_mean.append(gap.mean())
    return {
        "episodes": episodes,
        "steps": steps,
        "fingertip_gap_mm_mean": float(np.mean(gaps_mean)),
        "fingertip_gap_mm_max": float(np.max(gaps_max)),
        "steps_with_contact_fraction": contact_steps / (episodes * steps),
    }


def render_markdown(data: dict) -> str:
    """The MJX table against classic MuJoCo, then the classic and accuracy figures (the JSON of main)."""
    classic = data.get("classic") or {}
    shipped = data.get("classic_as_shipped") or {}
    slow = data.get("mjx_default_options") or []
    cps, sps = (x if x and x == x else None for x in (classic.get("steps_per_s"), shipped.get("steps_per_s")))
    threads = classic.get("threads")

    def versus(x, other):  # 0.22x below one, 10.6x above
        return None if not other else ratio(x / other, ".2f" if x < other else ".1f")

    rows = []
    for i, r in enumerate(data["mjx"]):
        d = slow[i]["steps_per_s"] if i < len(slow) else None
        rows.append([f"{r['num_envs']:,}", mega(r["steps_per_s"]), fixed(r["compile_s"], ".1f", " s"),
                     versus(r["steps_per_s"], cps), versus(r["steps_per_s"], sps),
                     None if d is None else f"{d / 1e6:.3g}M", versus(r["steps_per_s"], d)])
    lines = [markdown_table(
        ["envs", "MJX steps/s", "compile", f"vs classic MuJoCo, {threads} threads, same model",
         "vs classic, the arm as shipped (touch sensor on)", "MJX, MuJoCo's default solver options", "ours / default"],
        rows, "rrrrrrr"), ""]
    if data.get("options"):
        lines.append(f"MJX options: `{data['options']}`.")
    if all(r.get("cache_size_after_calls") == 1 for r in data["mjx"]):
        lines.append("`_cache_size()` is 1 after the timed calls in every row (no recompilation).")
    if cps:
        text = (f"Classic MuJoCo on the same host (`mujoco.rollout`, {threads} threads, {classic.get('nbatch', 0):,} "
                f"rollouts of {data.get('steps', 200)} steps): {mega(cps)} steps/s with the MJX env's model")
        lines.append(text + (f", {mega(sps)} with the arm as shipped (touch sensor on)." if sps else "."))
    acc = data.get("accuracy")
    if acc:
        lines.append(f"Fingertip gap to MuJoCo's default solver options (classic MuJoCo, {acc['episodes']} episodes of "
                     f"{acc['steps']} steps under random torques, {acc['steps_with_contact_fraction']:.0%} of the steps "
                     f"in contact): {acc['fingertip_gap_mm_mean']:.2f} mm on average, "
                     f"{acc['fingertip_gap_mm_max']:.1f} mm at worst.")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 4096, 65536])
    parser.add_argument("--steps", type=int, default=200, help="steps per lax.scan call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-default-options", action="store_true")
    parser.add_argument("--skip-classic", action="store_true", help="MJX rows only (no classic rollout, no accuracy gap)")
    parser.add_argument("--options", default="", metavar="KEY=VALUE,...",
                        help="solver iterations and disable flags (benchmarks/env_options.py) for MJX and classic alike")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    opts = parse_options(args.options)
    jax.config.update("jax_default_matmul_precision", "highest")

    results = {"device": jax.devices()[0].device_kind, "jax": jax.__version__, "mujoco": mujoco.__version__,
               "cpu_count": os.cpu_count(), "steps": args.steps, "mjx": [], "mjx_default_options": []}
    env = make_env(opts)
    results["options"] = describe(env.mj_model)
    print("options:", results["options"], flush=True)
    for n in args.envs:
        results["mjx"].append(time_mjx(env, n, args.steps, args.repeats))
        print("tuned", results["mjx"][-1], flush=True)
    if not args.skip_default_options:
        slow = default_options_env()
        for n in args.envs:
            results["mjx_default_options"].append(time_mjx(slow, n, args.steps, args.repeats))
            print("default options", results["mjx_default_options"][-1], flush=True)
    if args.skip_classic:
        results["classic"] = {"threads": 0, "steps_per_s": float("nan")}
    else:
        # the MJX env's own model (its solver options and disable flags, the touch sensor off
        # unless asked for), and the arm as classic MuJoCo users get it (the sensor on)
        results["classic"] = time_classic(args.steps, batch_per_thread=64, model=env.mj_model)
        print("classic, the MJX env's model", results["classic"], flush=True)
        results["classic_as_shipped"] = time_classic(args.steps, batch_per_thread=64)
        print("classic, the arm as shipped", results["classic_as_shipped"], flush=True)
        results["accuracy"] = accuracy_gap(tuned=env.mj_model)
        print("accuracy", results["accuracy"], flush=True)

    print(f"\nXLA_FLAGS={os.environ.get('XLA_FLAGS', '')!r}")
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
