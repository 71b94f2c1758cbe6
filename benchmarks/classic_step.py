"""Cost of one step of the classic ``Reacher3D-v0`` against gymnasium's ``Reacher-v5``.

What an off-policy learner such as SB3's TD3 pays per environment step, layer by layer:

* ``mj_step``: MuJoCo's physics alone on the env's model (``Reacher-v5`` makes
  ``frame_skip`` = 2 of them per step, ``Reacher3D-v0`` one);
* ``raw``: ``env.unwrapped.step`` with random actions (physics, observation, reward);
* ``gym.make``: through the wrappers ``gymnasium.make`` adds (order enforcing, the passive env
  checker, and for ``Reacher-v5`` its 50-step ``TimeLimit``);
* ``sb3``: as SB3's TD3 steps it, ``Monitor`` inside a one-env ``DummyVecEnv`` (only where
  stable-baselines3 is installed).

Every variant runs ``--steps`` steps per round, the variants interleaved, for ``--rounds``
rounds; the figure is the median over rounds of the mean time per ``step`` call (resets are
not timed). Interleaving keeps a busy, shared host from favouring whichever ran first.

Usage::

    python benchmarks/classic_step.py --rounds 7 --steps 5000 --json runs/classic_step.json
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from typing import Callable, Sequence

import gymnasium as gym
import mujoco
import numpy as np

import envs  # noqa: F401  (registers Reacher3D-v0)
from benchmarks._tables import fixed, markdown_table, ratio, show_and_save

ENV_IDS = ("Reacher3D-v0", "Reacher-v5")


def _have_sb3() -> bool:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return False
    return True


def _stepper(env_id: str, layer: str, seed: int) -> tuple[Callable[[np.ndarray], float], int]:
    """A function that runs one timed step under an action (n,) and returns its seconds."""
    made = gym.make(env_id)
    if layer == "mj_step":
        model, data = made.unwrapped.model, made.unwrapped.data
        made.reset(seed=seed)

        def physics(action):
            data.ctrl[:] = action
            start = time.perf_counter()
            mujoco.mj_step(model, data)
            return time.perf_counter() - start

        return physics, model.nu
    if layer in ("raw", "gym.make"):
        env = made.unwrapped if layer == "raw" else made
        env.reset(seed=seed)

        def gym_step(action):
            start = time.perf_counter()
            _, _, terminated, truncated, _ = env.step(action)
            took = time.perf_counter() - start
            if terminated or truncated or (layer == "raw" and getattr(env, "steps", 0) >= 500):
                env.reset()
            return took

        return gym_step, env.action_space.shape[0]
    if layer == "sb3":
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        made.close()
        vec = DummyVecEnv([lambda: Monitor(gym.make(env_id))])
        vec.seed(seed)
        vec.reset()

        def vec_step(action):
            start = time.perf_counter()
            vec.step(action[None, :])  # resets inside, as in training: part of the cost SB3 sees
            return time.perf_counter() - start

        return vec_step, vec.action_space.shape[0]
    raise ValueError(layer)


def measure(rounds: int, steps: int, seed: int = 0, layers: Sequence[str] | None = None) -> dict:
    """Median over rounds of the mean seconds per step, for every (env, layer)."""
    layers = list(layers or ["mj_step", "raw", "gym.make"] + (["sb3"] if _have_sb3() else []))
    steppers = {(e, layer): _stepper(e, layer, seed) for e in ENV_IDS for layer in layers}
    rng = np.random.default_rng(seed)
    per_round = {key: [] for key in steppers}
    for _ in range(rounds):
        for key, (step, n_act) in steppers.items():
            actions = rng.uniform(-1.0, 1.0, (steps, n_act)).astype(np.float32)
            per_round[key].append(sum(step(a) for a in actions) / steps)
    rows = []
    for (env_id, layer), times in per_round.items():
        rows.append(
            {
                "env": env_id,
                "layer": layer,
                "us_per_step_median": 1e6 * float(np.median(times)),
                "us_per_step_min": 1e6 * float(np.min(times)),
                "us_per_round": [1e6 * t for t in times],
            }
        )
    return {
        "rounds": rounds,
        "steps_per_round": steps,
        "layers": layers,
        "sb3_installed": _have_sb3(),
        "host": {"node": platform.node(), "machine": platform.machine(), "cpus": os.cpu_count()},
        "versions": {"mujoco": mujoco.__version__, "gymnasium": gym.__version__, "numpy": np.__version__},
        "rows": rows,
    }


LAYERS = {
    "mj_step": "one `mj_step` call (physics alone; Reacher-v5 makes 2 per step)",
    "raw": "`env.unwrapped.step` (physics, observation, reward)",
    "gym.make": "through `gymnasium.make`'s wrappers",
    "sb3": "as SB3's TD3 steps it (`Monitor` in a one-env `DummyVecEnv`)",
}


def render_markdown(data: dict) -> str:
    """Microseconds per step of each layer on both envs (median of the rounds) and their ratio."""
    by_key = {(r["env"], r["layer"]): r["us_per_step_median"] for r in data["rows"]}
    ours, theirs = ENV_IDS
    rows = []
    for layer in data["layers"]:
        a, b = by_key.get((ours, layer)), by_key.get((theirs, layer))
        rows.append([LAYERS.get(layer, layer), fixed(a, ".1f", " us"), fixed(b, ".1f", " us"),
                     None if a is None or not b else ratio(a / b)])
    table = markdown_table(["layer", f"`{ours}`", f"`{theirs}`", "ratio"], rows, "lrrr")
    note = (f"Median over {data['rounds']} interleaved round{'s' * (data['rounds'] != 1)} of "
            f"{data['steps_per_round']:,} steps per layer and env, random actions, resets not timed"
            + (" (except inside SB3's `DummyVecEnv`)" if "sb3" in data["layers"] else ""))
    versions = data.get("versions") or {}
    if versions:
        note += "; " + ", ".join(f"{k} {v}" for k, v in versions.items())
    if not data.get("sb3_installed", True):
        note += "; stable-baselines3 not installed, so no SB3 layer"
    return f"{table}\n\n{note}."


def main(argv: Sequence[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds (7)")
    p.add_argument("--steps", type=int, default=5000, help="steps per variant per round (5000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=str, default=None, help="write the results here")
    args = p.parse_args(argv)
    if args.rounds < 1 or args.steps < 1:
        p.error("--rounds and --steps must be >= 1")
    try:
        gym.make("Reacher-v5").close()
    except Exception as err:  # gymnasium's MuJoCo envs need its mujoco extra (imageio)
        p.exit(2, f"error: gymnasium's Reacher-v5 is unavailable ({type(err).__name__}: {err}); pip install 'gymnasium[mujoco]'\n")
    result = measure(args.rounds, args.steps, args.seed)
    show_and_save(result, render_markdown, args.json)
    return result


if __name__ == "__main__":
    main()
