"""Baseline: Stable-Baselines3 TD3 (PyTorch, default MLP actor) on the classic ``Reacher3D-v0``.

This is the setup a user would reach for instead of ``snntd3_jax``: SB3's TD3 as shipped, on
the classic-MuJoCo twin of the task (``envs.classic.Reacher3DEnv``), trained for a fixed
wall-clock budget on the same host as our run. It reports training env steps/s, the success
reached, and the training time to 0.95 success if it gets there.

What is trained (the JSON's ``hyperparameters`` records the values read back from the model):

* ``TD3("MlpPolicy", env)`` with every SB3 default (stable-baselines3 2.9.x): actor and twin
  critics MLP [400, 300] with ReLU, tanh-squashed actions; Adam, learning rate 1e-3; replay
  buffer 1e6; learning_starts 100; batch 256; tau 0.005; gamma 0.99; train_freq 1 step;
  gradient_steps 1; policy_delay 2; target_policy_noise 0.2; target_noise_clip 0.5.
* The one addition, as in SB3's TD3 example and the rl-zoo: exploration noise
  ``NormalActionNoise(mean=0, sigma=0.1)`` on each of the 3 action dimensions.
* One environment by default (SB3's default TD3 setup). ``--n-envs N`` trains on N copies
  (``--vec-env subproc`` or ``dummy``); SB3 then still does ``--gradient-steps`` (default 1)
  gradient steps per vector step, so ``--gradient-steps -1`` restores one per transition.

The clock. Training time starts when ``learn`` starts and stops when it reaches
``--budget-s``; model construction and every evaluation are excluded from it and reported
separately (``setup_s``, ``eval_time_s``, ``final_eval_s``). Env steps/s is transitions
collected per second of that training clock (gradient steps included, as in any TD3 run).

Evaluation. Every ``--eval-every-s`` seconds of training time (and once before the first
update), the deterministic policy (``model.predict(obs, deterministic=True)``, no noise) runs
``--eval-episodes`` full 500-step episodes of ``Reacher3D-v0``; after the budget,
``--final-eval-episodes`` more. Each evaluation draws fresh episodes (start pose and target):
episode seeds come from ``numpy.random.SeedSequence([0xE7A1, seed, block])``, one block per
evaluation, a stream that the training environments (seeded by SB3 with ``seed + i``) never
use. Per episode, from the classic env's info at its last step: ``reached`` (within 5 mm at
some step), ``held`` (within 5 mm for the last 50 consecutive steps, i.e. at the end of the
episode) and ``distance`` (final fingertip-to-target distance). The curve reports the rates of
both and the median final distance in mm. Episodes run in lockstep on ``--eval-envs`` env
copies spread over ``--eval-workers`` processes, with one batched policy call per step.

Time to 0.95: the training time (and env steps) of the first evaluation, periodic or final,
whose reached and held rates are both >= 0.95; null if none is. Its resolution is
``--eval-every-s``.

CPU threads. ``--torch-threads 0`` (the default) leaves torch's own choice (one intra-op
thread per core), which is what a user gets. On a small or shared CPU host whose cores are
busy, OpenMP's threads then fight over them and a TD3 update can get tens of times slower;
``--torch-threads 1`` avoids that. The JSON records the thread count used.

Fair setting. ``--probe-settings`` first trains ``--probe-s`` seconds (default 60) in a fresh
process for each of: CPU with one torch thread per usable core, CPU with one thread, and CUDA
if torch sees a GPU; each probe evaluates one episode only, so its figure is training env
steps/s. The long run then uses the fastest setting (``--device`` and ``--torch-threads`` are
replaced by it); the JSON's ``probe`` lists every probe and the one chosen. A fair figure
needs the host to itself: the JSON records the 1-minute load average before and after
training (``host.load_average``), and the script warns when other work was running.

Usage::

    python benchmarks/sb3_baseline.py --budget-s 600 --json runs/sb3.json --csv runs/sb3.csv
    python benchmarks/sb3_baseline.py --probe-settings --budget-s 1800 --json runs/sb3_fair.json

Needs the ``baseline`` extra (stable-baselines3, torch) besides the core install.
"""

from __future__ import annotations

import argparse
import csv
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import tempfile
import time
from typing import Callable, Sequence

import numpy as np

ENV_ID = "envs:Reacher3D-v0"  # "module:id" makes gym.make import (and so register) envs
SUCCESS_LEVEL = 0.95
EVAL_TAG = 0xE7A1
FINAL_BLOCK = 1_000_000  # SeedSequence block of the final evaluation
BUSY_LOAD = 1.0  # cores of other work (1-minute load average) above which the figure is not fair
CURVE_COLUMNS = (
    "wall_clock_s",
    "env_steps",
    "reached_rate",
    "held_rate",
    "median_final_distance_mm",
    "mean_final_distance_mm",
    "episodes",
    "phase",
)


# --- arguments ---------------------------------------------------------------------------
def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _default_workers() -> int:
    return max(1, min(16, _usable_cores()))


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--budget-s", type=float, default=600.0, help="training wall-clock budget, s (default 600)")
    p.add_argument("--eval-every-s", type=float, default=60.0, help="training seconds between evaluations (60)")
    p.add_argument("--eval-episodes", type=int, default=100, help="episodes per periodic evaluation (100)")
    p.add_argument("--final-eval-episodes", type=int, default=1000, help="episodes of the final evaluation (1000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="torch device (auto)")
    p.add_argument("--n-envs", type=int, default=1, help="training env copies (1, SB3's default)")
    p.add_argument("--vec-env", choices=("dummy", "subproc"), default="subproc", help="vector env for --n-envs > 1")
    p.add_argument(
        "--gradient-steps", type=int, default=1, help="gradient steps per vector step (1, SB3's default; -1: per transition)"
    )
    p.add_argument("--max-steps", type=int, default=None, help="also stop after this many env steps (none)")
    p.add_argument("--eval-envs", type=int, default=100, help="env copies stepped in lockstep when evaluating (100)")
    p.add_argument(
        "--eval-workers", type=int, default=_default_workers(), help="processes for evaluation envs; 0: in-process"
    )
    p.add_argument(
        "--torch-threads", type=int, default=0, help="torch intra-op threads; 0: torch's default (all cores)"
    )
    p.add_argument(
        "--probe-settings",
        action="store_true",
        help="time CPU (all cores), CPU (1 thread) and CUDA first; train with the fastest",
    )
    p.add_argument("--probe-s", type=float, default=60.0, help="training seconds of each probe (60)")
    p.add_argument("--json", type=str, default=None, help="write the results here")
    p.add_argument("--csv", type=str, default=None, help="write the evaluation curve here")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    args = p.parse_args(argv)
    if args.budget_s <= 0 or args.eval_every_s <= 0:
        p.error("--budget-s and --eval-every-s must be positive")
    if args.eval_episodes < 1 or args.final_eval_episodes < 1 or args.eval_envs < 1 or args.n_envs < 1:
        p.error("episode and env counts must be >= 1")
    if args.eval_workers < 0 or args.torch_threads < 0:
        p.error("--eval-workers and --torch-threads must be >= 0")
    if args.probe_s <= 0:
        p.error("--probe-s must be positive")
    return args


# --- device and thread probe -------------------------------------------------------------
def probe_candidates(cuda_available: bool, cores: int) -> list[dict]:
    """The settings ``--probe-settings`` times: CPU on every core, CPU on one, CUDA if present."""
    candidates = [{"device": "cpu", "torch_threads": cores}]
    if cores != 1:
        candidates.append({"device": "cpu", "torch_threads": 1})
    if cuda_available:
        candidates.append({"device": "cuda", "torch_threads": 0})
    return candidates


def run_probe(args: argparse.Namespace, setting: dict) -> dict:
    """Trains ``args.probe_s`` seconds with ``setting`` in a fresh process; its env steps/s."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "probe.json")
        cmd = [
            sys.executable, os.path.abspath(__file__),
            "--budget-s", str(args.probe_s), "--eval-every-s", "1e12",
            "--eval-episodes", "1", "--final-eval-episodes", "1", "--eval-envs", "1", "--eval-workers", "0",
            "--seed", str(args.seed), "--n-envs", str(args.n_envs), "--vec-env", args.vec_env,
            "--gradient-steps", str(args.gradient_steps),
            "--device", setting["device"], "--torch-threads", str(setting["torch_threads"]),
            "--json", out, "--quiet",
        ]  # fmt: skip
        env = dict(os.environ)
        if setting["torch_threads"] > 0:  # OpenMP's pool as large as torch's, not one per core
            env["OMP_NUM_THREADS"] = str(setting["torch_threads"])
        done = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if done.returncode != 0 or not os.path.isfile(out):
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
            return {**setting, "env_steps_per_s": None, "error": tail[0]}
        with open(out) as f:
            probe = json.load(f)
    tr = probe["training"]
    return {
        **setting,
        "torch_threads_used": probe["host"]["torch_threads"],
        "device_name": probe["host"]["cuda_device_name"] or probe["host"]["device"],
        "env_steps_per_s": tr["env_steps_per_s"],
        "env_steps": tr["env_steps"],
        "train_time_s": tr["train_time_s"],
        "load_average": probe["host"]["load_average"],
    }


def choose_setting(probes: list[dict]) -> dict:
    """The probe with the most env steps/s; ``ValueError`` if none ran."""
    ran = [p for p in probes if p.get("env_steps_per_s")]
    if not ran:
        raise ValueError("no probe setting ran: " + "; ".join(f"{p['device']}: {p.get('error')}" for p in probes))
    return max(ran, key=lambda p: p["env_steps_per_s"])


def _load_average() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


# --- evaluation envs ---------------------------------------------------------------------
class _EnvChunk:
    """A few classic envs stepped together; every episode runs until it ends (500 steps)."""

    def __init__(self, count: int):
        import gymnasium as gym

        self.envs = [gym.make(ENV_ID) for _ in range(count)]
        self.active = 0
        self.done = np.zeros(count, bool)
        self.obs = np.zeros((count, 18), np.float32)
        self.distance = np.zeros(count)
        self.reached = np.zeros(count, bool)
        self.held = np.zeros(count, bool)

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        self.active = len(seeds)
        self.done[:] = False
        for i, seed in enumerate(seeds):
            obs, info = self.envs[i].reset(seed=int(seed))
            self.obs[i] = obs
            self.distance[i], self.reached[i], self.held[i] = info["distance"], info["reached"], info["held"]
        return self.obs[: self.active].copy()

    def step(self, actions: np.ndarray):
        for i in range(self.active):
            if self.done[i]:
                continue
            obs, _, terminated, truncated, info = self.envs[i].step(actions[i])
            self.obs[i] = obs
            self.distance[i], self.reached[i], self.held[i] = info["distance"], info["reached"], info["held"]
            self.done[i] = terminated or truncated
        k = self.active
        return (
            self.obs[:k].copy(),
            self.distance[:k].copy(),
            self.reached[:k].copy(),
            self.held[:k].copy(),
            self.done[:k].copy(),
        )

    def close(self):
        for env in self.envs:
            env.close()


def _chunk_worker(conn, count: int) -> None:
    chunk = _EnvChunk(count)
    conn.send("ready")
    try:
        while True:
            cmd, payload = conn.recv()
            if cmd == "reset":
                conn.send(chunk.reset(payload))
            elif cmd == "step":
                conn.send(chunk.step(payload))
            else:
                break
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        chunk.close()
        conn.close()


class EvalPool:
    """``n_envs`` evaluation envs over ``workers`` processes (0: all in this process)."""

    def __init__(self, n_envs: int, workers: int):
        self.workers = min(workers, n_envs)
        self.n_envs = n_envs
        if self.workers == 0:
            self.sizes = [n_envs]
            self.chunks = [_EnvChunk(n_envs)]
            self.conns, self.procs = [], []
            return
        base, extra = divmod(n_envs, self.workers)
        self.sizes = [base + (i < extra) for i in range(self.workers)]
        ctx = mp.get_context("spawn")  # safe with CUDA and threads in the parent
        self.conns, self.procs = [], []
        for size in self.sizes:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_chunk_worker, args=(child, size), daemon=True)
            proc.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(proc)
        for conn in self.conns:
            if conn.recv() != "ready":
                raise RuntimeError("evaluation worker failed to start")

    def _call(self, cmd: str, payloads: list) -> list:
        if self.workers == 0:
            return [getattr(self.chunks[0], cmd)(payloads[0])]
        live = [i for i, p in enumerate(payloads) if p is not None]
        for i in live:
            self.conns[i].send((cmd, payloads[i]))
        return [self.conns[i].recv() if i in live else None for i in range(len(payloads))]

    def run(self, act: Callable[[np.ndarray], np.ndarray], seeds: Sequence[int]) -> dict:
        """Runs one episode per seed; returns arrays reached, held, distance (m, final)."""
        out = {"reached": [], "held": [], "distance": []}
        for start in range(0, len(seeds), self.n_envs):
            round_seeds = list(seeds[start : start + self.n_envs])
            parts, offset = [], 0
            for size in self.sizes:
                part = round_seeds[offset : offset + size]
                parts.append(part if part else None)
                offset += size
            counts = [len(p) if p else 0 for p in parts]
            obs = np.concatenate([o for o in self._call("reset", parts) if o is not None])
            while True:
                actions = np.asarray(act(obs), np.float32).reshape(len(obs), -1)
                split, offset = [], 0
                for c in counts:
                    split.append(actions[offset : offset + c] if c else None)
                    offset += c
                results = [r for r in self._call("step", split) if r is not None]
                obs = np.concatenate([r[0] for r in results])
                done = np.concatenate([r[4] for r in results])
                if done.all():
                    break
            out["distance"].append(np.concatenate([r[1] for r in results]))
            out["reached"].append(np.concatenate([r[2] for r in results]))
            out["held"].append(np.concatenate([r[3] for r in results]))
        return {k: np.concatenate(v) for k, v in out.items()}

    def close(self):
        for conn in self.conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self.procs:
            proc.join(timeout=10)
            if proc.is_alive():
                proc.terminate()
        for chunk in getattr(self, "chunks", []):
            chunk.close()


def episode_seeds(seed: int, block: int, n: int) -> list[int]:
    """Seeds of the ``n`` episodes of evaluation ``block``, apart from training's streams."""
    state = np.random.SeedSequence([EVAL_TAG, seed, block]).generate_state(n, np.uint32)
    return [int(s) for s in state]


def summarise(result: dict) -> dict:
    d_mm = 1000.0 * result["distance"]
    return {
        "episodes": int(len(d_mm)),
        "reached_rate": float(np.mean(result["reached"])),
        "held_rate": float(np.mean(result["held"])),
        "median_final_distance_mm": float(np.median(d_mm)),
        "mean_final_distance_mm": float(np.mean(d_mm)),
    }


def success(row: dict) -> bool:
    return row["reached_rate"] >= SUCCESS_LEVEL and row["held_rate"] >= SUCCESS_LEVEL


# --- training ----------------------------------------------------------------------------
def _make_callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class BudgetCallback(BaseCallback):
        """Stops at the training budget and evaluates every ``eval_every_s`` training seconds.

        The training clock is wall time since ``learn`` started minus the time spent here
        evaluating.
        """

        def __init__(self, budget_s, eval_every_s, max_steps, evaluate):
            super().__init__(verbose=0)
            self.budget_s = budget_s
            self.eval_every_s = eval_every_s
            self.max_steps = max_steps
            self.evaluate = evaluate
            self.t0 = 0.0
            self.eval_s = 0.0
            self.next_eval = 0.0
            self.stopped_by = "learn returned"

        def train_time(self) -> float:
            return time.perf_counter() - self.t0 - self.eval_s

        def _run_eval(self, t: float) -> None:
            e0 = time.perf_counter()
            self.evaluate(t, self.num_timesteps)
            self.eval_s += time.perf_counter() - e0
            while self.next_eval <= t:
                self.next_eval += self.eval_every_s

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()
            self._run_eval(0.0)

        def _on_step(self) -> bool:
            t = self.train_time()
            if t >= self.budget_s:
                self.stopped_by = "budget"
                return False
            if self.max_steps is not None and self.num_timesteps >= self.max_steps:
                self.stopped_by = "max_steps"
                return False
            if t >= self.next_eval:
                self._run_eval(t)
            return True

    return BudgetCallback


def _hyperparameters(model, sigma: float) -> dict:
    return {
        "policy": "MlpPolicy",
        "net_arch": model.policy.net_arch,
        "activation_fn": model.policy.activation_fn.__name__,
        "learning_rate": float(model.learning_rate) if not callable(model.learning_rate) else "schedule",
        "buffer_size": int(model.buffer_size),
        "learning_starts": int(model.learning_starts),
        "batch_size": int(model.batch_size),
        "tau": float(model.tau),
        "gamma": float(model.gamma),
        "train_freq": [int(model.train_freq.frequency), str(model.train_freq.unit.value)],
        "gradient_steps": int(model.gradient_steps),
        "policy_delay": int(model.policy_delay),
        "target_policy_noise": float(model.target_policy_noise),
        "target_noise_clip": float(model.target_noise_clip),
        "action_noise": f"NormalActionNoise(mean=0, sigma={sigma})",
    }


def main(argv: Sequence[str] | None = None) -> dict:
    args = parse_args(argv)
    import gymnasium as gym

    try:
        import stable_baselines3 as sb3
        import torch
    except ImportError as err:
        print(f"error: {err.name} is not installed; pip install -e '.[baseline]' (stable-baselines3, torch)", file=sys.stderr)
        sys.exit(2)
    try:
        import envs  # noqa: F401  (gym.make's "envs:Reacher3D-v0" imports it)
    except ImportError:
        print("error: this Python does not have snntd3_jax installed (no module 'envs'); pip install -e '.[baseline]'",
              file=sys.stderr)
        sys.exit(2)
    from stable_baselines3 import TD3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    wall0 = time.perf_counter()
    probe = None
    if args.probe_settings:
        if args.device == "cuda" and not torch.cuda.is_available():
            print("error: --device cuda but torch sees no CUDA device", file=sys.stderr)
            sys.exit(2)
        probes = []
        for setting in probe_candidates(torch.cuda.is_available(), _usable_cores()):
            log(f"probe: {setting['device']}, torch threads {setting['torch_threads'] or 'default'}, {args.probe_s:g} s ...")
            probes.append(run_probe(args, setting))
            rate = probes[-1]["env_steps_per_s"]
            log(f"  {'failed: ' + probes[-1]['error'] if rate is None else f'{rate:.1f} env steps/s'}")
        try:
            best = choose_setting(probes)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        args.device, args.torch_threads = best["device"], best["torch_threads"]
        probe = {"probe_s": args.probe_s, "probes": probes, "chosen": {k: best[k] for k in ("device", "torch_threads")}}
        log(f"chosen: {args.device}, torch threads {args.torch_threads or 'default'} ({best['env_steps_per_s']:.1f} env steps/s)")
    if args.device == "cuda" and not torch.cuda.is_available():
        print("error: --device cuda but torch sees no CUDA device", file=sys.stderr)
        sys.exit(2)
    if args.torch_threads > 0:
        torch.set_num_threads(args.torch_threads)

    # setup, off the training clock
    s0 = time.perf_counter()
    if args.n_envs == 1:
        env = gym.make(ENV_ID)  # TD3 wraps it in Monitor and DummyVecEnv, as for any user
    else:
        vec_cls = SubprocVecEnv if args.vec_env == "subproc" else DummyVecEnv
        env = make_vec_env(ENV_ID, n_envs=args.n_envs, seed=args.seed, vec_env_cls=vec_cls)
    sigma = 0.1
    n_actions = env.action_space.shape[-1]
    noise = NormalActionNoise(mean=np.zeros(n_actions), sigma=sigma * np.ones(n_actions))
    model = TD3(
        "MlpPolicy",
        env,
        action_noise=noise,
        gradient_steps=args.gradient_steps,
        seed=args.seed,
        device=args.device,
        verbose=0,
    )
    pool = EvalPool(args.eval_envs, args.eval_workers)
    setup_s = time.perf_counter() - s0
    device = str(model.device)
    log(
        f"SB3 {sb3.__version__} TD3, torch {torch.__version__} on {device}"
        f"{' (' + torch.cuda.get_device_name(model.device) + ')' if model.device.type == 'cuda' else ''}, "
        f"{args.n_envs} train env(s), budget {args.budget_s:g} s, setup {setup_s:.1f} s"
    )

    def act(obs: np.ndarray) -> np.ndarray:
        return model.predict(obs, deterministic=True)[0]

    curve: list[dict] = []

    def evaluate(t: float, steps: int) -> None:
        e0 = time.perf_counter()
        row = summarise(pool.run(act, episode_seeds(args.seed, len(curve), args.eval_episodes)))
        row.update(wall_clock_s=float(t), env_steps=int(steps), phase="periodic", eval_s=time.perf_counter() - e0)
        curve.append(row)
        log(
            f"  t={t:7.1f} s  steps={steps:8d}  reached={row['reached_rate']:.3f}  held={row['held_rate']:.3f}  "
            f"median d={row['median_final_distance_mm']:.1f} mm  (eval {row['eval_s']:.1f} s)"
        )

    callback = _make_callback_class()(args.budget_s, args.eval_every_s, args.max_steps, evaluate)
    load_before = _load_average()
    try:
        model.learn(total_timesteps=args.max_steps or 10**12, callback=callback, progress_bar=False)
        train_time = callback.train_time()
        load_after = _load_average()
        env_steps = int(model.num_timesteps)
        f0 = time.perf_counter()
        final = summarise(pool.run(act, episode_seeds(args.seed, FINAL_BLOCK, args.final_eval_episodes)))
        final_eval_s = time.perf_counter() - f0
    finally:
        pool.close()
        env.close()
    final.update(wall_clock_s=float(train_time), env_steps=env_steps, phase="final", eval_s=final_eval_s)

    own_threads = torch.get_num_threads() if model.device.type == "cpu" else 1
    hit = next((row for row in curve + [final] if success(row)), None)
    result = {
        "baseline": "stable-baselines3 TD3, MlpPolicy defaults, NormalActionNoise(sigma=0.1)",
        "env": "Reacher3D-v0 (classic MuJoCo)",
        "versions": {
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "host": {
            "node": platform.node(),
            "machine": platform.machine(),
            "usable_cores": _usable_cores(),
            "device": device,
            "cuda_device_name": torch.cuda.get_device_name(model.device) if model.device.type == "cuda" else None,
            "torch_threads": torch.get_num_threads(),
            "load_average": {
                "before_training": load_before,
                "after_training": load_after,
                # the last minute of training ran our own threads: what is left is someone else's
                "other_work_estimate": None if load_after is None else max(0.0, load_after - own_threads),
            },
        },
        "config": {k: v for k, v in vars(args).items() if k not in ("json", "csv", "quiet")},
        "probe": probe,
        "hyperparameters": _hyperparameters(model, sigma),
        "training": {
            "budget_s": args.budget_s,
            "train_time_s": train_time,
            "env_steps": env_steps,
            "env_steps_per_s": env_steps / train_time if train_time > 0 else float("nan"),
            "gradient_steps": int(getattr(model, "_n_updates", 0)),
            "episodes": int(getattr(model, "_episode_num", 0)),
            "stopped_by": callback.stopped_by,
            "setup_s": setup_s,
            "eval_time_s": callback.eval_s,
            "final_eval_s": final_eval_s,
            "total_wall_s": time.perf_counter() - wall0,
        },
        "curve": curve,
        "final_eval": final,
        "time_to_0.95": None
        if hit is None
        else {"train_time_s": hit["wall_clock_s"], "env_steps": hit["env_steps"], "phase": hit["phase"]},
    }

    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2, default=_json_default)
    if args.csv:
        os.makedirs(os.path.dirname(os.path.abspath(args.csv)), exist_ok=True)
        with open(args.csv, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CURVE_COLUMNS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(curve + [final])
    print_summary(result)
    other = result["host"]["load_average"]["other_work_estimate"]
    if other is not None and other > BUSY_LOAD:
        print(
            f"warning: about {other:.1f} cores of other work were running on this host during training, "
            "so its env steps/s is not a fair figure",
            file=sys.stderr,
        )
    return result


def _json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


def render_markdown(result: dict) -> str:
    """The run in one table, then its success curve (the JSON of main)."""
    from benchmarks._tables import markdown_table

    tr, fe, t95 = result["training"], result["final_eval"], result["time_to_0.95"]
    host = result.get("host") or {}
    rows = [
        ("training budget", f"{tr['budget_s']:.0f} s"),
        ("device", f"{host.get('cuda_device_name') or host.get('device', '?')} (torch threads: {host.get('torch_threads', '?')})"),
        ("env steps/s in training", f"{tr['env_steps_per_s']:.1f}"),
        ("env steps in the budget", f"{tr['env_steps']:,}"),
        (f"success at the end ({fe['episodes']:,} fresh targets)",
         f"reached {fe['reached_rate']:.3f}, held {fe['held_rate']:.3f} (median final distance "
         f"{fe['median_final_distance_mm']:.0f} mm)"),
        ("time to 0.95", f"not reached within {tr['budget_s']:.0f} s" if t95 is None
         else f"{t95['train_time_s']:.0f} s of training, {t95['env_steps']:,} env steps"),
    ]
    table = markdown_table(["", "SB3 TD3 (classic MuJoCo)"], rows)
    curve = [[f"{r['wall_clock_s']:.0f} s", None if r.get("env_steps") is None else f"{r['env_steps']:,}",
              f"{r['episodes']:,}", f"{r['reached_rate']:.3f}", None if r.get("held_rate") is None else f"{r['held_rate']:.3f}",
              f"{r['median_final_distance_mm']:.0f} mm"] for r in result["curve"] + [fe]]
    return table + "\n\n" + markdown_table(
        ["training time", "env steps", "targets", "reached", "held", "median final distance"], curve, "rrrrrr")


def print_summary(result: dict) -> None:
    tr, fe, hp = result["training"], result["final_eval"], result["hyperparameters"]
    t95 = result["time_to_0.95"]
    rows = [
        ("baseline", f"SB3 {result['versions']['stable_baselines3']} TD3 MlpPolicy {hp['net_arch']}, sigma 0.1"),
        ("device", result["host"]["cuda_device_name"] or result["host"]["device"]),
        ("torch threads", str(result["host"]["torch_threads"])),
        ("train envs", str(result["config"]["n_envs"])),
        ("training time", f"{tr['train_time_s']:.1f} s of {tr['budget_s']:g} s ({tr['stopped_by']})"),
        ("env steps", f"{tr['env_steps']:,}"),
        ("env steps/s", f"{tr['env_steps_per_s']:.1f}"),
        ("gradient steps", f"{tr['gradient_steps']:,}"),
        ("eval time (excluded)", f"{tr['eval_time_s']:.1f} s periodic + {tr['final_eval_s']:.1f} s final"),
        (f"final reached ({fe['episodes']} ep)", f"{fe['reached_rate']:.3f}"),
        (f"final held ({fe['episodes']} ep)", f"{fe['held_rate']:.3f}"),
        ("final median distance", f"{fe['median_final_distance_mm']:.1f} mm"),
        (
            "time to 0.95",
            "not reached"
            if t95 is None
            else f"{t95['train_time_s']:.1f} s, {t95['env_steps']:,} steps ({t95['phase']} eval)",
        ),
    ]
    if result.get("probe"):
        rates = ", ".join(
            f"{p['device']} x{p['torch_threads'] or 'default'}: "
            + ("failed" if p["env_steps_per_s"] is None else f"{p['env_steps_per_s']:.1f}")
            for p in result["probe"]["probes"]
        )
        rows.insert(1, (f"probe ({result['probe']['probe_s']:g} s each)", rates + " env steps/s"))
    width = max(len(k) for k, _ in rows)
    print("-" * (width + 40))
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    print("-" * (width + 40), flush=True)


if __name__ == "__main__":
    main()
    sys.exit(0)
