#!/usr/bin/env python3
"""SB3 TD3's training env steps/s on gymnasium's Reacher-v5 against our Reacher3D-v0, same host.

A control for benchmarks/sb3_baseline.py: if SB3 trains no faster on Reacher-v5 (the 2-D
reacher of gymnasium's MuJoCo suite, whose SB3 TD3 figures users quote) than on our classic
``Reacher3D-v0``, then our env and its wrappers are not what sets SB3's pace on this host; the
host is. Each env trains ``--seconds`` of wall clock in its own process, one after the other,
with the same TD3 settings as sb3_baseline.py (SB3 defaults, NormalActionNoise sigma 0.1) and
the same torch thread count, and no evaluation; ``--repeats`` rounds alternate the two (round r
seeds both with ``--seed`` + r), and the ratio is that of the medians.

    python benchmarks/sb3_env_control.py --seconds 90 --repeats 2 --json sb3_control.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

ENVS = {"Reacher-v5": "Reacher-v5", "Reacher3D-v0": "envs:Reacher3D-v0"}


def train_for(env_id: str, seconds: float, threads: int, seed: int) -> dict:
    """Trains SB3 TD3 on ``env_id`` until ``seconds`` of wall clock have passed; its env steps/s."""
    import gymnasium as gym
    import numpy as np
    import torch
    from stable_baselines3 import TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    if threads > 0:
        torch.set_num_threads(threads)
    env = gym.make(env_id)
    n = env.action_space.shape[-1]
    model = TD3("MlpPolicy", env, action_noise=NormalActionNoise(np.zeros(n), 0.1 * np.ones(n)), seed=seed,
                device="cpu", verbose=0)

    class Clock(BaseCallback):
        def _on_training_start(self):
            self.start = time.perf_counter()

        def _on_step(self):
            return time.perf_counter() - self.start < seconds

    clock = Clock()
    model.learn(total_timesteps=10**12, callback=clock)
    elapsed = time.perf_counter() - clock.start
    return {"env": env_id, "env_steps": int(model.num_timesteps), "seconds": elapsed,
            "env_steps_per_s": model.num_timesteps / elapsed, "torch_threads": torch.get_num_threads()}


def render_markdown(data: dict) -> str:
    """One row per env: SB3's training env steps/s, then the ratio."""
    from benchmarks._tables import markdown_table

    rows = [[r.get("repeat", 0) + 1, r["name"], f"{r['env_steps_per_s']:.1f}", f"{r['env_steps']:,}", f"{r['seconds']:.0f} s",
             r["torch_threads"]] for r in data["rows"]]
    table = markdown_table(["round", "env", "SB3 TD3 env steps/s", "env steps", "training", "torch threads"], rows,
                           align="rlrrrr")
    return table + f"\n\nReacher3D-v0 / Reacher-v5, medians: {data['ratio_reacher3d_to_reacher_v5']:.2f}.\n"


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0, help="training wall clock per env (60)")
    parser.add_argument("--torch-threads", type=int, default=0, help="0: torch's default (one per core)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=2, help="rounds of both envs (2)")
    parser.add_argument("--json", default=None)
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.torch_threads < 0 or args.repeats < 1:
        parser.error("--seconds must be positive, --torch-threads >= 0 and --repeats >= 1")
    if args.worker:
        print(json.dumps(train_for(ENVS[args.worker], args.seconds, args.torch_threads, args.seed)))
        return {}
    rows = []
    for repeat in range(args.repeats):
        for name in ENVS:  # a fresh process each: neither run inherits the other's warm caches or threads
            cmd = [sys.executable, os.path.abspath(__file__), "--worker", name, "--seconds", str(args.seconds),
                   "--torch-threads", str(args.torch_threads), "--seed", str(args.seed + repeat)]
            done = subprocess.run(cmd, capture_output=True, text=True)
            if done.returncode != 0:
                tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
                print(f"error: {name}: {tail[0]}", file=sys.stderr)
                sys.exit(2)
            rows.append(dict(json.loads(done.stdout.strip().splitlines()[-1]), name=name, repeat=repeat))
            print(f"{name}: {rows[-1]['env_steps_per_s']:.1f} env steps/s ({rows[-1]['env_steps']} steps in {rows[-1]['seconds']:.0f} s)")
    median = {name: statistics.median(r["env_steps_per_s"] for r in rows if r["name"] == name) for name in ENVS}
    result = {"rows": rows, "ratio_reacher3d_to_reacher_v5": median["Reacher3D-v0"] / median["Reacher-v5"],
              "load_average_after": os.getloadavg()[0], "cores": os.cpu_count()}
    print(f"Reacher3D-v0 / Reacher-v5, medians: {result['ratio_reacher3d_to_reacher_v5']:.3f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
    return result


if __name__ == "__main__":
    main()
