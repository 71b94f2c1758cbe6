#!/usr/bin/env python3
"""Peers side by side: our SAN and MLP (TD3) against Brax PPO and Brax SAC on the same task.

Each contender trains in its own process, one after the other, until its policy reaches 0.95
reached **and** 0.95 held on the same 1,000 fresh targets, or until a wall-clock budget runs
out (compile included). Every contender is scored by the same code on the same targets:
``snntd3_jax.policy.evaluation.evaluate_mjx`` on ``Reacher3D()`` from one fixed key (``EVAL_SEED``,
which no training seed uses), with the deterministic policy, on a common grid of wall-clock
points (every ``--eval-interval-s``, at the first chance after each grid point: after a chunk
for ours, after a Brax training epoch for Brax). Scoring time counts against the budget of
every contender alike.

    python benchmarks/peers.py --contenders snn mlp brax_ppo brax_sac --json runs/peers.json
    python benchmarks/peers.py --contenders snn brax_ppo brax_sac --budget-s 180 --json runs/peers_short.json
    python benchmarks/peers.py --contenders snn brax_ppo --sweep --json runs/peers_ppo.json
    python benchmarks/peers.py --render runs/peers.json runs/peers_ppo.json --markdown peers.md --plot peers.png
    python benchmarks/peers.py --smoke --contenders snn brax_ppo --json /tmp/peers.json   # CPU, seconds
    python benchmarks/peers.py --contenders snn brax_ppo --ours-options "--num-envs 1024 --n-step 3" --json runs/p.json

A call that times a Brax contender always runs our SAN first, on the same card, so that every
ratio in the table comes from one call (``snn`` is added when missing).

Contenders:

* ``snn`` and ``mlp``: ``TrainConfig()`` defaults with that actor, or the ``train.py`` options
  of ``--ours-options`` (a recipe other than the defaults, shown in the table); the programs
  ``train.py`` compiles (``snntd3_jax.training.programs.compile_programs``), run by its driver
  (``snntd3_jax.training.driver.run``) with one hook, ``Scoring``, which scores on the grid
  below and stops the run. ``train.py``'s own hooks stay out: its time budget leaves out
  compile and evaluation, it evaluates on a new key each time and it writes checkpoints.
* ``brax_ppo`` and ``brax_sac``: brax 0.14.2 through ``envs.brax`` with MuJoCo Playground's
  published hyperparameters for its dm_control-suite tasks (``brax_ppo_config`` and
  ``brax_sac_config`` in ``mujoco_playground/config/dm_control_suite_params.py``), changed only
  where this task needs it: ``episode_length`` 500; ``num_resets_per_eval`` 0, since that
  setting exists to undo the replay of cached first states that ``envs.brax`` does not do
  (every episode already draws a fresh start and target); ``num_timesteps`` and
  ``num_evals`` set so that training runs until stopped and yields to the host after every
  PPO training step or every 250 SAC actor steps; Brax's own evaluator does not run (PPO
  ``run_evals=False``; SAC 0.14.2 has no such switch and no ``policy_params_fn``, so its
  ``Evaluator`` is replaced for the run by one that scores with our code instead).
  ``--sweep`` first runs a few variants of their most sensitive settings (learning rate,
  reward scaling, number of envs, discount; ``SWEEP``) at ``--sweep-budget-s``, then the best
  at the full budget.

The compile levers are each contender's own: ours run as ``train.py`` would run their config
(its ``matmul_precision`` for the physics, ``network_precision`` for the networks, and
``triton_gemm``: float32 physics, TF32 networks and Triton GEMMs off in the defaults); the Brax
contenders run with ``jax_default_matmul_precision`` = ``--matmul-precision`` (default 'highest')
and Triton GEMMs on unless ``--peer-triton-gemm false``, so that each lever we use can be measured
for them too. No contender uses the persistent compilation cache, so every compile is cold.
Compile time is the sum of the tracing, lowering
and XLA-compile durations that JAX reports (``jax.monitoring``); ours compiles its three
programs concurrently, so that sum can exceed the wall-clock they took. Env steps per second
are those of training between the first and the last scoring point, scoring time left out
(so compile, which comes before the first point, is outside it too).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

from snntd3_jax.training.driver import Hook

ROOT = Path(__file__).resolve().parent.parent
OURS = ("snn", "mlp")
BRAX = ("brax_ppo", "brax_sac")
CONTENDERS = OURS + BRAX
LABELS = {"snn": "snntd3_jax SAN (TD3)", "mlp": "snntd3_jax MLP (TD3)", "brax_ppo": "Brax PPO", "brax_sac": "Brax SAC"}
EVAL_SEED = 7_770_001  # the 1,000 targets: no training seed or other benchmark uses this key
EVAL_EPISODES = 1000
SUCCESS = 0.95

# MuJoCo Playground, mujoco_playground/config/dm_control_suite_params.py, brax_ppo_config:
# the values shared by its dm_control-suite tasks (num_timesteps and num_evals are set below).
PPO_PUBLISHED = dict(
    reward_scaling=10.0, normalize_observations=True, action_repeat=1, unroll_length=30, num_minibatches=32,
    num_updates_per_batch=16, discounting=0.995, learning_rate=1e-3, entropy_cost=1e-2, num_envs=2048,
    batch_size=1024,
)
# The same file, brax_sac_config (q_network_layer_norm=True goes to the network factory).
SAC_PUBLISHED = dict(
    reward_scaling=1.0, normalize_observations=True, action_repeat=1, discounting=0.99, learning_rate=1e-3,
    num_envs=128, batch_size=512, grad_updates_per_step=8, max_replay_size=1048576 * 4, min_replay_size=8192,
)
# One setting changed per variant; with the published point, five members per algorithm (the
# sweep that chose our defaults had four, benchmarks/pages/success.md).
SWEEP = {
    "brax_ppo": [{}, {"learning_rate": 3e-4}, {"reward_scaling": 1.0}, {"num_envs": 1024}, {"discounting": 0.99}],
    "brax_sac": [{}, {"learning_rate": 3e-4}, {"reward_scaling": 10.0}, {"num_envs": 256}, {"discounting": 0.995}],
}
# CPU smoke sizes (--smoke): tiny networks' worth of work, short episodes, few targets.
SMOKE = dict(episode_length=20, eval_episodes=8, budget_s=20.0, eval_interval_s=5.0)
PPO_SMOKE = dict(num_envs=4, batch_size=4, unroll_length=5, num_minibatches=4, num_updates_per_batch=1)
SAC_SMOKE = dict(num_envs=4, batch_size=16, grad_updates_per_step=1, min_replay_size=32, max_replay_size=1024)
OURS_SMOKE = dict(num_envs=4, batch_size=16, hidden=16, timesteps=2, updates_per_iter=2, warmup_steps=16,
                  iters_per_chunk=4, buffer_size=256)


class PeersError(Exception):
    """A usage error: one line, exit code 2."""


class _Stop(Exception):
    """Raised from a Brax callback to end training once scored (success or budget)."""


# -- the common scoring ----------------------------------------------------------------------
class Scorer:
    """Scores a policy on the fixed targets on a wall-clock grid and decides when to stop.

    ``clock()`` is seconds since the contender started (before it built anything). ``due()``
    says whether a grid point has passed since the last score or the budget is spent.
    """

    def __init__(self, budget_s: float, interval_s: float, episode_length: int, episodes: int):
        self.start = time.perf_counter()
        self.budget_s, self.interval_s = budget_s, interval_s
        self.episode_length, self.episodes = episode_length, episodes
        self.curve: list[dict[str, Any]] = []
        self.eval_s = 0.0
        self._next = 0.0

    def clock(self) -> float:
        return time.perf_counter() - self.start

    def due(self) -> bool:
        now = self.clock()
        return now >= self._next or now >= self.budget_s

    def env(self):
        from envs import Reacher3D

        return Reacher3D(episode_length=self.episode_length)

    def key(self):
        import jax

        return jax.random.PRNGKey(EVAL_SEED)

    def record(self, evaluate: Callable[[], Any], env_steps: int | None) -> bool:
        """Runs ``evaluate()`` (an ``EvalMetrics``), appends the point; True when training should stop."""
        start = time.perf_counter()
        summary = evaluate().summary()
        self.eval_s += time.perf_counter() - start
        now = self.clock()
        point = {"wall_s": round(now, 3), "env_steps": env_steps, "reached": summary["reached_rate"],
                 "held": summary["held_rate"], "final_distance_mm_median": summary["final_distance_mm_median"],
                 "eval_s": round(self.eval_s, 3)}  # scoring time so far, this point's included
        self.curve.append(point)
        self._next = (math.floor(now / self.interval_s) + 1) * self.interval_s
        print(f"  {now:7.1f}s {env_steps if env_steps is not None else '?':>12} steps: reached {point['reached']:.3f} "
              f"held {point['held']:.3f}", flush=True)
        return min(point["reached"], point["held"]) >= SUCCESS or now >= self.budget_s


class CompileClock:
    """Sums the compile-stage durations JAX reports (tracing, lowering, XLA compile)."""

    EVENTS = ("/jax/core/compile/jaxpr_trace_duration", "/jax/core/compile/jaxpr_to_mlir_module_duration",
              "/jax/core/compile/backend_compile_duration")

    def __init__(self):
        import jax

        self.seconds = 0.0
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, event: str, duration: float, **_) -> None:
        if event in self.EVENTS:
            self.seconds += duration


# -- contenders (each in its own process) ----------------------------------------------------
class Scoring(Hook):
    """The run driver's hook for our contender: after each chunk, stop on a non-finite loss, else score
    the policy when a grid point has passed, and end the run at success or when the budget is spent."""

    def __init__(self, scorer: Scorer):
        self.scorer = scorer

    def start(self, run) -> None:
        self.key = self.scorer.key()

    def after_chunk(self, run, report) -> None:
        env_steps = int(report.metrics.env_steps)
        if not bool(report.metrics.finite):
            raise RuntimeError(f"non-finite loss or parameter after {env_steps} env steps")
        evaluate = lambda: run.programs.evaluate(run.policy_params(), self.key, run.hp)  # noqa: E731
        if self.scorer.due() and self.scorer.record(evaluate, env_steps):
            run.request_stop("scored: 0.95 reached and held, or the budget spent")


def run_ours(actor: str, scorer: Scorer, overrides: dict, smoke: bool) -> dict[str, Any]:
    """Our contender: train.py's programs (compile_programs) run by its driver with the scoring hook."""
    import jax

    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training.driver import run
    from snntd3_jax.training.programs import OneDevice, compile_programs
    from snntd3_jax.training.trainer import make_train

    sizes = dict(OURS_SMOKE, episode_length=scorer.episode_length) if smoke else {}
    # the scoring sets the targets and the stop: a recipe's sizes apply, its eval and stop settings do not
    config = TrainConfig.of(**{**sizes, **overrides, "actor": actor, "eval_episodes": scorer.episodes,
                               "stop_success": 0.0}).without_end()
    hp, key = config.hyperparams(), jax.random.PRNGKey(config.run.seed)
    programs = compile_programs(make_train(config), OneDevice(), key=key, hp=hp, echo=lambda _: None)
    run(programs, programs.init(key, hp), [Scoring(scorer)], config, hp=hp)
    return {"settings": config.flat(), "compile_wall_s": programs.compile_s}


def _brax_scoring(scorer: Scorer):
    """``score(make_policy, params)``: the deterministic Brax policy on the fixed targets (jitted once)."""
    import jax

    from snntd3_jax.policy.evaluation import evaluate_mjx

    env, key, cache = scorer.env(), scorer.key(), {}

    def score(make_policy, params):
        if "fn" not in cache:
            def evaluate(params):
                act = make_policy(params, deterministic=True)
                return evaluate_mjx(env, lambda obs: act(obs, key)[0], key, scorer.episodes)

            cache["fn"] = jax.jit(evaluate)
        return cache["fn"](params)

    return score


def run_brax_ppo(scorer: Scorer, overrides: dict, smoke: bool, policy_path: Path | None = None) -> dict[str, Any]:
    """Brax PPO until scored at success or out of budget; its last scored policy goes to
    ``policy_path`` (``brax_policy.save_ppo_policy``), for posture_trap.py's ``--brax-ppo``."""
    from brax.training.agents.ppo import train as ppo

    from envs.brax import BraxReacher3D, wrap_for_training

    settings = dict(PPO_PUBLISHED, **(PPO_SMOKE if smoke else {}), **overrides)
    per_training_step = settings["batch_size"] * settings["unroll_length"] * settings["num_minibatches"]
    cap = 10**6 * per_training_step  # never reached: training ends by _Stop
    score = _brax_scoring(scorer)
    scored: dict[str, Any] = {}

    def policy_params_fn(current_step, make_policy, params):
        if current_step > 0 and scorer.due():
            scored["params"] = params
            if scorer.record(lambda: score(make_policy, params), int(current_step)):
                raise _Stop

    env = BraxReacher3D(episode_length=scorer.episode_length)
    try:
        ppo.train(env, num_timesteps=cap, num_evals=10**6 + 1, episode_length=env.episode_length,
                  wrap_env_fn=wrap_for_training, num_resets_per_eval=0, run_evals=False, seed=0,
                  policy_params_fn=policy_params_fn, **settings)
    except _Stop:
        pass
    extra: dict[str, Any] = {"settings": settings}
    if policy_path is not None and "params" in scored:
        from benchmarks.brax_policy import save_ppo_policy

        save_ppo_policy(policy_path, scored["params"], env.observation_size, env.action_size, settings)
        extra["policy"] = str(policy_path)
    return extra


def run_brax_sac(scorer: Scorer, overrides: dict, smoke: bool) -> dict[str, Any]:
    from unittest import mock

    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    from envs.brax import BraxReacher3D, wrap_for_training

    settings = dict(SAC_PUBLISHED, **(SAC_SMOKE if smoke else {}), **overrides)
    actor_steps_per_epoch = 25 if smoke else 250
    prefill = -(-settings["min_replay_size"] // settings["num_envs"]) * settings["num_envs"]
    epochs = 10**6
    cap = prefill + epochs * actor_steps_per_epoch * settings["num_envs"]
    score = _brax_scoring(scorer)
    pending: dict[str, Any] = {}

    class ScoringEvaluator:
        """Stands in for Brax's Evaluator: keeps the parameters for progress_fn, runs no rollout."""

        def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
            pending["params"] = policy_params
            return dict(training_metrics)

    def progress_fn(current_step, metrics):
        params = pending.pop("params")
        if current_step > 0 and scorer.due() and scorer.record(lambda: score(make_policy, params), int(current_step)):
            raise _Stop

    def network_factory(*args, **kwargs):
        return sac_networks.make_sac_networks(*args, q_network_layer_norm=True, **kwargs)

    make_policy = None  # the run's own, taken from the Evaluator it builds

    def evaluator(eval_env, eval_policy_fn, **kwargs):
        nonlocal make_policy
        make_policy = eval_policy_fn.func  # functools.partial(make_policy, deterministic=...)
        return ScoringEvaluator()

    env = BraxReacher3D(episode_length=scorer.episode_length)
    try:
        with mock.patch.object(sac.acting, "Evaluator", evaluator):
            sac.train(env, num_timesteps=cap, num_evals=epochs + 1, episode_length=env.episode_length,
                      wrap_env_fn=wrap_for_training, seed=0, network_factory=network_factory,
                      progress_fn=progress_fn, **settings)
    except _Stop:
        pass
    return {"settings": settings, "q_network_layer_norm": True, "actor_steps_per_epoch": actor_steps_per_epoch}


def compile_levers(name: str, overrides: dict, args) -> tuple[str, bool]:
    """The default matmul precision and whether XLA's Triton GEMMs are on for contender ``name``:
    ours as their config says (the defaults, or the recipe's overrides), as ``train.py`` would
    run them; Brax's as ``--matmul-precision`` and ``--peer-triton-gemm``."""
    if name in OURS:
        from snntd3_jax.config import TrainConfig

        program = TrainConfig.of(**overrides).program
        return program.matmul_precision, program.triton_gemm
    return args.matmul_precision, args.peer_triton_gemm == "true"


def worker(args) -> int:
    """One contender in this process; writes its result JSON to ``args.result``."""
    from snntd3_jax.training import runtime

    overrides = json.loads(args.overrides)
    ours = args.worker in OURS
    precision, triton_gemm = compile_levers(args.worker, overrides, args)
    runtime.configure(precision, compilation_cache=False, triton_gemm=triton_gemm)  # before JAX starts
    import jax

    length = SMOKE["episode_length"] if args.smoke else 500
    episodes = SMOKE["eval_episodes"] if args.smoke else EVAL_EPISODES
    scorer = Scorer(args.budget_s, args.eval_interval_s, length, episodes)
    clock = CompileClock()
    if ours:
        extra = run_ours(args.worker, scorer, overrides, args.smoke)
    elif args.worker == "brax_ppo":
        extra = run_brax_ppo(scorer, overrides, args.smoke, Path(args.result).with_suffix(".policy.npz"))
    else:
        extra = run_brax_sac(scorer, overrides, args.smoke)
    wall_s = scorer.clock()
    curve = scorer.curve
    last_steps = curve[-1]["env_steps"] if curve else 0
    result = {
        "name": args.worker, "overrides": overrides, "budget_s": args.budget_s, "card": jax.devices()[0].device_kind,
        "backend": jax.default_backend(), "jax": jax.__version__, "matmul_precision": precision,
        "triton_gemm": triton_gemm,
        "eval_episodes": episodes, "episode_length": length, "eval_seed": EVAL_SEED, "wall_s": wall_s,
        "compile_s": clock.seconds, "eval_s": scorer.eval_s, "env_steps": last_steps,
        "env_steps_per_s": steady_rate(curve), "curve": curve, **summarise(curve), **extra,
    }
    Path(args.result).write_text(json.dumps(result, indent=1) + "\n")
    return 0


def steady_rate(curve: list[dict]) -> float | None:
    """Env steps per second of training between the first and the last scoring (None with one point).

    The first point comes after the first chunk or epoch, so compile is outside the window;
    the scoring inside it is subtracted.
    """
    if len(curve) < 2:
        return None
    first, last = curve[0], curve[-1]
    seconds = (last["wall_s"] - first["wall_s"]) - (last["eval_s"] - first["eval_s"])
    return (last["env_steps"] - first["env_steps"]) / seconds if seconds > 0 else None


def summarise(curve: list[dict]) -> dict[str, Any]:
    """The first point with reached and held >= 0.95 (or None) and the best point by the lower rate."""
    success = next((p for p in curve if min(p["reached"], p["held"]) >= SUCCESS), None)
    best = max(curve, key=lambda p: (min(p["reached"], p["held"]), -p["wall_s"]), default=None)
    return {"success": success, "best": best}


# -- the driver ------------------------------------------------------------------------------
def ours_overrides(options: str) -> dict[str, Any]:
    """The TrainConfig fields that the ``train.py`` options in ``options`` set, e.g. ``"--n-step 3"``."""
    from snntd3_jax.cli import train as train_cli
    from snntd3_jax.config import TrainConfig

    parser = train_cli.build_parser()
    parser.exit_on_error = False
    try:
        args, rest = parser.parse_known_args(shlex.split(options))
    except (argparse.ArgumentError, ValueError) as err:
        raise PeersError(f"--ours-options: {err}") from None
    if rest:
        raise PeersError(f"--ours-options: not train.py options: {' '.join(rest)}")
    overrides = train_cli.option_overrides(args)
    if "actor" in overrides:
        raise PeersError("--ours-options: the actor is the contender's (snn or mlp), not an option")
    try:
        TrainConfig.of(**overrides)
    except ValueError as err:
        raise PeersError(f"--ours-options: {err}") from None
    return overrides


def _run_contender(name: str, overrides: dict, budget_s: float, args, out_dir: Path, tag: str) -> dict[str, Any]:
    result = out_dir / f"{tag}.json"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", name, "--overrides", json.dumps(overrides),
           "--budget-s", str(budget_s), "--eval-interval-s", str(args.eval_interval_s),
           "--matmul-precision", args.matmul_precision, "--peer-triton-gemm", args.peer_triton_gemm,
           "--result", str(result)] + (["--smoke"] if args.smoke else [])
    print(f"== {tag}: {LABELS[name]} {overrides or ''} budget {budget_s:.0f}s", flush=True)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    limit = budget_s * 1.5 + 600  # a hung child must not hold the whole call
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=ROOT, env=env, timeout=limit)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        code = "timeout"
    if code != 0 or not result.is_file():
        return {"name": name, "overrides": overrides, "budget_s": budget_s, "error": f"exit {code} after "
                f"{time.perf_counter() - start:.0f}s", "curve": []}
    return json.loads(result.read_text())


def _rank(run: dict) -> tuple:
    """Sort key, best first: reached 0.95 sooner, else a higher best lower-rate, else sooner."""
    if run.get("success"):
        return (0, run["success"]["wall_s"])
    best = run.get("best")
    return (1, -min(best["reached"], best["held"]) if best else 0.0)


def drive(args) -> int:
    contenders = list(dict.fromkeys(args.contenders))
    if any(c in BRAX for c in contenders) and "snn" not in contenders:
        print("peers.py: adding snn, the reference every Brax contender is compared with on this card", flush=True)
        contenders.insert(0, "snn")
    budget = SMOKE["budget_s"] if args.smoke and args.budget_s is None else (args.budget_s or 600.0)
    sweep_budget = SMOKE["budget_s"] if args.smoke else args.sweep_budget_s
    out_dir = Path(args.json).resolve().with_suffix("")
    out_dir.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "host": platform.node(),
                            "command": shlex.join(["python", "benchmarks/peers.py", *sys.argv[1:]]), "budget_s": budget,
                            "sweep_budget_s": sweep_budget if args.sweep else None, "smoke": args.smoke,
                            "runs": [], "sweeps": {}}
    ours = ours_overrides(args.ours_options) if args.ours_options else {}
    for name in contenders:
        overrides: dict = dict(ours) if name in OURS else {}
        if args.sweep and name in BRAX:
            members = SWEEP[name][: 2 if args.smoke else None]
            trials = [_run_contender(name, m, sweep_budget, args, out_dir, f"{name}_sweep{i}") for i, m in enumerate(members)]
            data["sweeps"][name] = trials
            ok = [t for t in trials if "error" not in t]
            if ok:
                overrides = sorted(ok, key=_rank)[0]["overrides"]
            _write(args.json, data)
        data["runs"].append(_run_contender(name, overrides, budget, args, out_dir, name))
        _write(args.json, data)
    cards = {r.get("card") for r in data["runs"] if r.get("card")}
    data["card"] = ", ".join(sorted(cards))
    _write(args.json, data)
    if args.markdown:
        Path(args.markdown).write_text(render_markdown(data))
    if args.plot:
        plot(data, args.plot)
    print(render_markdown(data))
    return 0 if all("error" not in r for r in data["runs"]) else 1


def _write(path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=1) + "\n")


# -- rendering -------------------------------------------------------------------------------
def _calls(data) -> list[dict]:
    """One benchmark call's JSON, or a list of them (several calls rendered together)."""
    return data if isinstance(data, list) else [data]


def _describe(run: dict, reference: dict | None) -> list[str]:
    if "error" in run:
        return [LABELS.get(run["name"], run["name"]), _overrides(run), "failed: " + run["error"], "", "", "", "", ""]
    success, best = run.get("success"), run.get("best") or {}
    if success:
        outcome = f"**{success['wall_s']:.0f} s** to 0.95 (reached {success['reached']:.3f}, held {success['held']:.3f})"
        steps = success["env_steps"]
    else:
        outcome = (f"not in {run['budget_s']:.0f} s; best reached {best.get('reached', float('nan')):.3f}, "
                   f"held {best.get('held', float('nan')):.3f} at {best.get('wall_s', float('nan')):.0f} s")
        steps = best.get("env_steps")
    ratio = ""
    if reference and reference is not run and reference.get("success") and success:
        ratio = f"{success['wall_s'] / reference['success']['wall_s']:.2f}x"
    return [LABELS.get(run["name"], run["name"]), _overrides(run), outcome,
            _steps(steps), "-" if run.get("env_steps_per_s") is None else f"{run['env_steps_per_s'] / 1e3:.1f}k",
            f"{run['compile_s']:.1f} s" + (f" ({run['compile_wall_s']:.1f} s wall)" if run.get("compile_wall_s") else ""),
            ratio, run.get("card", "")]


def _steps(steps) -> str:
    if not steps:
        return "-"
    return f"{steps / 1e6:.2f}M" if steps >= 100_000 else f"{steps:,}"


def _overrides(run: dict) -> str:
    changed = ", ".join(f"{k}={v}" for k, v in (run.get("overrides") or {}).items())
    return changed or ("defaults" if run["name"] in OURS else "published")


def _portable(command: str) -> str:
    """``command`` with the folder of its output files written as DIR, as run_all's pages write it."""
    words = shlex.split(command)
    for i, word in enumerate(words[:-1]):
        if word in ("--json", "--plot"):
            words[i + 1] = f"DIR/{Path(words[i + 1]).name}"
    return shlex.join(words)


def render_markdown(data) -> str:
    """The comparison table (one block per call, each with its own SAN reference) and the sweeps."""
    lines = []
    for call in _calls(data):
        runs = call["runs"]
        reference = next((r for r in runs if r["name"] == "snn" and "error" not in r), None)
        lines += [f"{call['date']}, {call.get('card', '')}, budget {call['budget_s']:.0f} s wall-clock (compile included):",
                  "", "    " + _portable(call["command"]), "",
                  "| contender | settings | time to 0.95 reached and held, or best within budget | env steps then "
                  "| env steps/s | compile | time / SAN's | card |",
                  "| --- | --- | --- | ---: | ---: | ---: | ---: | --- |"]
        lines += ["| " + " | ".join(_describe(r, reference)) + " |" for r in runs]
        for name, trials in (call.get("sweeps") or {}).items():
            lines += ["", f"Sweep of {LABELS[name]}, {call['sweep_budget_s']:.0f} s each (the best went on to the full budget):", "",
                      "| settings | outcome | env steps then | env steps/s |", "| --- | --- | ---: | ---: |"]
            for t in trials:
                row = _describe(t, None)
                lines.append(f"| {row[1]} | {row[2]} | {row[3]} | {row[4]} |")
        lines.append("")
    return "\n".join(lines)


def plot(data, path) -> None:
    """Held rate against wall-clock for every contender's full-budget run (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    calls = _calls(data)
    for i, call in enumerate(calls):
        for run in call["runs"]:
            if not run.get("curve"):
                continue
            label = LABELS.get(run["name"], run["name"]) + (f" (call {i + 1})" if len(calls) > 1 else "")
            ax.plot([p["wall_s"] for p in run["curve"]], [p["held"] for p in run["curve"]], marker="o", ms=3, label=label,
                    ls=["-", "--", ":", "-."][i % 4])
    ax.axhline(SUCCESS, color="grey", lw=0.8)
    ax.set(xlabel="wall-clock since start, s (compile included)", ylabel=f"held rate, {EVAL_EPISODES:,} fixed targets",
           ylim=(0, 1.02))
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--contenders", nargs="+", choices=CONTENDERS, default=list(CONTENDERS))
    parser.add_argument("--budget-s", type=float, default=None, help="wall-clock per contender, compile included (default 600)")
    parser.add_argument("--sweep", action="store_true", help="sweep the Brax contenders' sensitive settings first")
    parser.add_argument("--sweep-budget-s", type=float, default=180.0, help="wall-clock per sweep member (default 180)")
    parser.add_argument("--eval-interval-s", type=float, default=None, help="wall-clock grid of the scoring (default 15; smoke 5)")
    parser.add_argument("--ours-options", default="", metavar='"OPTIONS"',
                        help="train.py options for our contenders instead of the defaults, e.g. \"--num-envs 1024 "
                             "--n-step 3\" (their stopping options play no part: the scoring decides)")
    parser.add_argument("--matmul-precision", default="highest", choices=("highest", "high", "default"),
                        help="the Brax contenders' jax_default_matmul_precision (ours follow their config's)")
    parser.add_argument("--peer-triton-gemm", default="true", choices=("true", "false"),
                        help="the Brax contenders' XLA Triton GEMMs (ours follow their config's)")
    parser.add_argument("--json", type=str, help="where the results go (per-run files beside it, in a folder of its name)")
    parser.add_argument("--markdown", type=str, help="also write the table here")
    parser.add_argument("--plot", type=str, help="also draw held rate against wall-clock here (PNG)")
    parser.add_argument("--render", nargs="+", metavar="JSON", help="only render these result files (one per call)")
    parser.add_argument("--smoke", action="store_true", help="tiny sizes and budgets for a CPU check")
    parser.add_argument("--worker", choices=CONTENDERS, help=argparse.SUPPRESS)
    parser.add_argument("--overrides", default="{}", help=argparse.SUPPRESS)
    parser.add_argument("--result", help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.eval_interval_s is None:
        args.eval_interval_s = SMOKE["eval_interval_s"] if args.smoke else 15.0
    try:
        if args.worker:
            return worker(args)
        if args.render:
            data = []
            for path in args.render:
                try:
                    data.append(json.loads(Path(path).read_text()))
                except (OSError, ValueError) as err:
                    raise PeersError(f"cannot read {path}: {err}") from None
            if args.markdown:
                Path(args.markdown).write_text(render_markdown(data))
            if args.plot:
                plot(data, args.plot)
            print(render_markdown(data))
            return 0
        if not args.json:
            raise PeersError("--json FILE is required (or --render FILES)")
        if args.budget_s is not None and args.budget_s <= 0 or args.eval_interval_s <= 0:
            raise PeersError("--budget-s and --eval-interval-s must be > 0")
        return drive(args)
    except PeersError as err:
        print(f"peers.py: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
