#!/usr/bin/env python3
"""SAN execution time per action at batch 1: plain numpy, JAX on the CPU, JAX on the GPU.

The observations are 1,000 states of the random-target task visited by the policy itself
(one per episode, at a random step of its first 100). Each implementation is timed per call with
``time.perf_counter`` around the call and, for JAX, ``block_until_ready`` (so asynchronous
dispatch is not mistaken for execution), after 50 untimed calls. All three must produce the
same actions; the table gives the largest difference from the numpy actions.

    python benchmarks/exec_time.py --checkpoint checkpoints/reacher3d_snn --json exec.json
"""

from __future__ import annotations

import argparse
import platform

import jax
import jax.numpy as jnp
import numpy as np

import envs
from benchmarks._tables import fixed, markdown_table, sci, show_and_save
from snntd3_jax.policy.evaluation import time_policy, visited_observations
from snntd3_jax.policy.loader import load_policy


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def render_markdown(data: dict) -> str:
    """One row per implementation: median and p95 ms per action, largest difference to numpy's actions."""
    rows = [[r["implementation"], r["device"], fixed(r["median_ms"], ".3f", " ms"), fixed(r["p95_ms"], ".3f", " ms"),
             sci(r.get("max_diff"))] for r in data["rows"]]
    return markdown_table(["implementation", "device", "median", "p95", "max difference to numpy's actions"], rows, "llrrr")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default="checkpoints/reacher3d_snn")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jax.config.update("jax_default_matmul_precision", "highest")
    policy = load_policy(args.checkpoint)
    obs = visited_observations(envs.Reacher3D(), policy.apply, 1000, 100, 2027)
    numpy_fn = policy.numpy_policy()
    reference = np.stack([numpy_fn(o) for o in obs])
    rows = [{"implementation": "numpy (CPU)", "device": cpu_name(), "times": time_policy(numpy_fn, obs), "max_diff": 0.0}]
    for device in {d.platform: d for d in jax.devices() + jax.devices("cpu")}.values():
        params = jax.device_put(policy.params, device)
        fn = jax.jit(lambda p, o: policy.module.apply(p, o, policy.neuron))
        on_device = [jax.device_put(jnp.asarray(o), device) for o in obs]
        actions = np.stack([np.asarray(fn(params, o)) for o in on_device])
        times = time_policy(lambda o: fn(params, o), on_device, jax.block_until_ready)
        name = cpu_name() if device.platform == "cpu" else device.device_kind
        rows.append({"implementation": f"JAX ({device.platform})", "device": name, "times": times,
                     "max_diff": float(np.abs(actions - reference).max())})
    results = {"checkpoint": args.checkpoint, "observations": len(obs), "rows": [
        {**{k: v for k, v in r.items() if k != "times"}, "median_ms": float(np.median(r["times"]) * 1e3),
         "p95_ms": float(np.percentile(r["times"], 95) * 1e3)} for r in rows]}
    print(f"SAN {policy.config.network.hidden}x2 IF neurons, T={policy.config.network.timesteps}, batch 1, {len(obs)} observations")
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
