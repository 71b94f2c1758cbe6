"""The registry of benchmark stages and of the pages that show them.

A stage is one entry of ``STAGES``: how ``run_all.py`` runs it (``run(args, out)``, which
leaves ``out/<output>.json``), the file it writes (``output``: its name, or a function of
run_all's options), how that file renders as markdown (``render``, and ``views`` for further
tables of the same file, named in a page as ``NAME:VIEW``), its headline figures for the
summary (``headline``, see benchmarks/headlines.py) and the page under benchmarks/pages/
that shows it (``page``, a key of ``PAGES``).

A stage script with fixed arguments is one entry through ``script_stage``, e.g.::

    script_stage("energy", energy_table, "energy_table.py: ...", "--checkpoint", CHECKPOINT, "--json", "{json}",
                 page="energy", headline=headlines.energy)

with ``energy_table`` imported from benchmarks above and ``render_markdown(data)`` in the
script; then a block ``<!-- rendered: energy -->`` on its page shows the table once
``benchmarks/results/energy.json`` exists.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import ModuleType
from typing import Any, Callable

from benchmarks import (
    classic_step, cli_runs, compile_parts, compile_time, energy_table, env_profile, env_throughput, env_variants, exec_time,
    following, headlines, imu_broad, live_latency, peers, posture_trap, recipe_probe, sb3_baseline, sb3_env_control, scan_scaling,
    sim2sim_table, startup_cost, train_throughput,
)
from benchmarks.runner import load_json, python_command, run_command, script_run

CHECKPOINT = "checkpoints/reacher3d_snn"  # the released policy


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of run_all.py (see the module docstring)."""

    name: str
    about: str  # one line for run_all.py --help
    run: Callable  # run(args, out): runs the stage's commands, leaving out/<output>.json
    render: Callable[[dict], str] | None = None  # None: the stage adds to another stage's file
    views: dict[str, Callable[[dict], str]] = dataclasses.field(default_factory=dict)
    headline: Callable[[dict], list] | None = None
    output: str | Callable | None = None  # the file stem it writes (default: its name), or a function of the args
    page: str | None = None
    opt_in: bool = False  # runs only when named in --stages (it takes long)


@dataclasses.dataclass(frozen=True)
class Page:
    """A page under benchmarks/pages/: its title and a line on what it measures."""

    title: str
    about: str


def script_stage(name: str, module: ModuleType, about: str, *argv, page: str, headline: Callable | None = None,
                 opt_in: bool = False) -> Stage:
    """The stage of one benchmarks/ script run with ``argv`` (``{json}``: its output file), rendered by its
    ``render_markdown``."""
    script = f"benchmarks/{Path(module.__file__).name}"
    return Stage(name, about, script_run(script, *argv, name=name), module.render_markdown, headline=headline,
                 page=page, opt_in=opt_in)


def output_name(stage: str, args) -> str:
    """The file stem that ``stage`` writes with run_all's options ``args``."""
    output = STAGES[stage].output
    return output(args) if callable(output) else (output or stage)


# -- run functions of the stages whose commands depend on run_all's options -------------------
ENV_VARIANTS = ["iter=2,on=warmstart+sensor", "iter=2,on=sensor", "on=sensor", "", "physics=only"]


def _bench(script: str, *args) -> list[str]:
    return python_command(f"benchmarks/{script}", *args)


def run_env(args, out: Path) -> None:
    run_command(_bench("env_throughput.py", "--envs", *args.env_envs, "--skip-default-options", "--json",
                       out / "env.json"), out, "env")


def run_env_variants(args, out: Path) -> None:
    variants = [a for v in ENV_VARIANTS for a in ("--variant", v)]
    run_command(_bench("env_variants.py", "--envs", 256, 65536, *variants, "--json", out / "env_variants.json"),
                out, "env_variants")


def run_env_solver(args, out: Path) -> None:
    run_command(_bench("env_variants.py", "--envs", 256, "--variant", "", "--variant", "solver=cg", "--json",
                       out / "env_solver.json"), out, "env_solver")


def run_env_linalg(args, out: Path) -> None:
    run_command(_bench("env_variants.py", "--envs", 256, 4096, "--variant", "linalg=library", "--variant",
                       "linalg=unrolled", "--json", out / "env_linalg.json"), out, "env_linalg")


def run_env_profile(args, out: Path) -> None:
    run_command(_bench("env_profile.py", "--envs", 256, "--steps", 50, "--out", out / "profile",
                       "--variant", ENV_VARIANTS[0], "--variant", ""), out, "env_profile")
    rows = load_json(out / "profile" / "summary.json")
    if rows is not None:
        (out / "env_profile.json").write_text(json.dumps({"rows": rows}, indent=2))


def run_throughput(args, out: Path) -> None:
    run_command(_bench("train_throughput.py", "--envs", *args.throughput_envs, "--actors", "snn", "mlp",
                       "--iters-per-chunk", args.iters_per_chunk, "--json", out / "throughput.json"), out, "throughput")


def _named(option: str, default: str) -> Callable[[Any], str]:
    """The results file stem of a stage whose run_all option ``--OPTION`` names it (``default``
    without it), so that another comparison keeps a table of its own."""
    def name(args) -> str:
        return getattr(args, option, None) or default
    name.__doc__ = f"{default}.json, or --{option.replace('_', '-')}'s."
    return name


peers_name = _named("peers_name", "peers")
recipe_name = _named("recipe_name", "recipe")
posture_name = _named("posture_name", "posture")


def compile_name(args) -> str:
    """compile.json, compile_concurrent.json, or --compile-name's: another set of levers keeps a table of its own."""
    return args.compile_name or ("compile_concurrent" if args.compile_concurrent else "compile")


def run_compile(args, out: Path) -> None:
    levers = [w for lever in args.compile_levers for w in ("--lever", lever)]
    name = compile_name(args)
    concurrent = ["--concurrent"] if args.compile_concurrent else []
    run_command(_bench("compile_time.py", "--warm", *concurrent, "--num-envs", args.num_envs, *levers,
                       "--json", out / f"{name}.json"), out, name)


def run_baseline(args, out: Path) -> None:
    # SB3 at its fastest setting on this host (CPU on all cores, CPU on one thread, CUDA), 30 minutes
    run_command(_bench("sb3_baseline.py", "--probe-settings", "--budget-s", f"{args.baseline_budget_s:.0f}",
                       "--final-eval-episodes", args.eval_episodes, "--json", out / "baseline.json"), out, "baseline")


def scan_name(args) -> str:
    """scan.json (float32), scan_tf32.json, or scan_CANDIDATE.json."""
    if args.scan_candidate:
        return f"scan_{args.scan_candidate}"
    return {"highest": "scan", "default": "scan_tf32"}.get(args.scan_precision, f"scan_{args.scan_precision}")


def run_scan(args, out: Path) -> None:
    name = scan_name(args)
    # a recipe_probe.py candidate brings its own envs and precision; the defaults take this call's
    config = (["--candidate", args.scan_candidate] if args.scan_candidate
              else ["--num-envs", args.num_envs, "--network-precision", args.scan_precision])
    run_command(_bench("scan_scaling.py", "--members", *args.scan_members, *config, "--iters-per-chunk", 25,
                       "--warmup-steps", 0, "--json", out / f"{name}.json"), out, name)


def run_peers(args, out: Path) -> None:
    name = peers_name(args)
    run_command(_bench("peers.py", "--contenders", *args.peers_contenders, "--budget-s", args.peers_budget_s,
                       "--matmul-precision", args.peers_matmul_precision, "--peer-triton-gemm", args.peers_triton_gemm,
                       "--eval-interval-s", args.peers_eval_interval_s, *(["--sweep"] if args.peers_sweep else []),
                       *([f"--ours-options={args.peers_ours_options}"] if args.peers_ours_options else []),
                       "--json", out / f"{name}.json", "--plot", out / f"{name}.png"), out, name)


def run_recipe(args, out: Path) -> None:
    name = recipe_name(args)
    run_command(_bench("recipe_probe.py", *[w for c in args.recipe_candidates for w in ("--candidate", c)],
                       "--seeds", *args.seeds, "--time-budget", args.recipe_budget_s, "--cache", args.recipe_cache,
                       *([f"--extra={args.recipe_extra}"] if args.recipe_extra else []), "--out", out / f"{name}_runs",
                       "--json", out / f"{name}.json"), out, name)  # the runs' policies stay, for evaluate.py later


def run_sim2sim(args, out: Path) -> None:
    run_command(_bench("sim2sim_table.py", "--checkpoint", args.sim2sim_checkpoint, "--episodes", 1000, "--seed", 777,
                       "--json", out / "sim2sim.json"), out, "sim2sim")


def _policies(args) -> list[str]:
    """--checkpoint options for the release and run_all's --candidates, in that order."""
    return [w for policy in (f"release={CHECKPOINT}", *args.candidates) for w in ("--checkpoint", policy)]


def following_name(args) -> str:
    """following.json, or --posture-name's NAME_following.json."""
    return f"{args.posture_name}_following" if getattr(args, "posture_name", None) else "following"


def run_posture(args, out: Path) -> None:
    ppo = [w for policy in args.brax_ppo for w in ("--brax-ppo", policy)]
    name = posture_name(args)
    run_command(_bench("posture_trap.py", *_policies(args), *ppo, "--json", out / f"{name}.json"), out, name)


def run_following(args, out: Path) -> None:
    name = following_name(args)
    given = []  # following.py's own episodes unless run_all was given others
    if args.following_seed is not None:
        given += ["--seed", args.following_seed]
    if args.following_episodes is not None:
        given += ["--episodes", args.following_episodes]
    run_command(_bench("following.py", *_policies(args), *given, "--json", out / f"{name}.json"), out, name)


def run_broad(args, out: Path) -> None:
    if args.broad_dir is None or not Path(args.broad_dir).is_dir():
        print(f"  broad: skipped, no folder of BROAD trials (--broad-dir {args.broad_dir or 'DIR'})", flush=True)
        return
    run_command(_bench("imu_broad.py", args.broad_dir, "--json", out / "broad.json"), out, "broad")


# -- the registry ----------------------------------------------------------------------------
def _registry(*stages: Stage) -> dict[str, Stage]:
    return {stage.name: stage for stage in stages}


STAGES: dict[str, Stage] = _registry(
    Stage("env", "env_throughput.py: MJX at 256 / 4,096 / 65,536 envs, classic MuJoCo on all cores", run_env,
          env_throughput.render_markdown, headline=headlines.env, page="env"),
    Stage("env_variants", "env_variants.py: the env step under the option sets of its table", run_env_variants,
          env_variants.render_markdown, page="env"),
    Stage("env_solver", "env_variants.py: the env step at 256 envs with MJX's CG solver instead of Newton",
          run_env_solver, env_variants.render_markdown, page="env"),
    Stage("env_linalg", "env_variants.py: the env step at 256 / 4,096 envs with MJX's Cholesky unrolled (the default) "
          "and as library calls", run_env_linalg, env_variants.render_markdown, headline=headlines.env_linalg, page="env"),
    Stage("env_profile", "env_profile.py: kernels per env step at 256 envs (profiler trace)", run_env_profile,
          env_profile.render_markdown, page="env"),
    Stage("throughput", "train_throughput.py: train step at 256 / 1,024 / 4,096 envs, SAN and MLP", run_throughput,
          train_throughput.render_markdown, headline=headlines.throughput, page="throughput"),
    Stage("compile", "compile_time.py --warm: cold and warm persistent-cache compile", run_compile,
          compile_time.render_markdown, output=compile_name, page="compile"),
    script_stage("compile_parts", compile_parts, "compile_parts.py: the pieces of a training iteration of the "
                 "defaults (env step, actor, updates, iteration, chunk, evaluation, init), each compiled alone from "
                 "an empty cache", "--json", "{json}", page="compile"),
    Stage("success", "train.py --stop-success 0.95 for each of --seeds (SAN)", cli_runs.run_success,
          cli_runs.render_success, {"compile": cli_runs.render_success_compile, "curve": cli_runs.render_success_curve},
          headlines.success, page="success"),
    Stage("mlp", "the same for the MLP actor, first seed, same budget", cli_runs.run_mlp, output="success"),
    Stage("evaluate", f"evaluate.py --episodes 1000 --seed {cli_runs.EVAL_SEED} on every run of the two above",
          cli_runs.run_evaluate, output="success"),
    Stage("baseline", "sb3_baseline.py --probe-settings: SB3 TD3 on classic MuJoCo at its fastest device and thread "
          "setting, 30 minutes (extra: baseline; only when named, and alone on the host)", run_baseline,
          sb3_baseline.render_markdown, headline=headlines.baseline, page="baseline", opt_in=True),
    script_stage("sb3_control", sb3_env_control, "sb3_env_control.py: SB3 TD3's env steps/s on Reacher-v5 and on "
                 "Reacher3D-v0, same host (extra: baseline; only when named)", "--seconds", 90, "--json", "{json}",
                 page="baseline", opt_in=True),
    script_stage("classic_step", classic_step, "classic_step.py: us per step, classic Reacher3D-v0 and gymnasium's "
                 "Reacher-v5 (gymnasium[mujoco]; SB3 layer: extra baseline)", "--json", "{json}", page="baseline"),
    script_stage("exec", exec_time, "exec_time.py: SAN per action at batch 1 (numpy, JAX CPU, JAX GPU)",
                 "--json", "{json}", page="exec", headline=headlines.exec_time),
    Stage("scan", "scan_scaling.py: 1 / 16 / 64 members in one vmap (--scan-precision)", run_scan,
          scan_scaling.render_markdown, headline=headlines.scan, output=scan_name, page="scan"),
    script_stage("energy", energy_table, "energy_table.py: firing rates and the energy proxy of the released SAN",
                 "--checkpoint", CHECKPOINT, "--json", "{json}", page="energy", headline=headlines.energy),
    Stage("imu", "evaluate.py --imu synthetic: the released SAN following an IMU stream",
          script_run("evaluate.py", "--checkpoint", CHECKPOINT, "--imu", "synthetic", "--json", "{json}", name="imu"),
          cli_runs.render_imu, headline=headlines.imu, page="imu"),
    script_stage("live_latency", live_latency, "live_latency.py: the released SAN following a live LSL stream over the "
                 "loopback for 10 minutes: latency, real-time factor, drift, against the file replay (CPU; extra: live)",
                 "--json", "{json}", page="imu", headline=headlines.live_latency, opt_in=True),
    Stage("sim2sim", "sim2sim_table.py: the released SAN on MJX and classic MuJoCo, 1,000 identical episodes "
          "(--sim2sim-checkpoint)", run_sim2sim, sim2sim_table.render_markdown, headline=headlines.sim2sim,
          page="sim2sim"),
    script_stage("startup", startup_cost, "startup_cost.py: what a train.py process spends outside its run: the "
                 "imports, the device's start, the exit, each in fresh processes", "--json", "{json}", page="recipe"),
    Stage("recipe", "recipe_probe.py: train.py to 0.95 from a cold cache, today's defaults and the FastTD3-style "
          "candidates (--recipe-candidates; only when named)", run_recipe, recipe_probe.render_markdown,
          headline=headlines.recipe, output=recipe_name, page="recipe", opt_in=True),
    Stage("peers", "peers.py: SAN, MLP, Brax PPO and SAC to 0.95 under one wall-clock budget each (extra: brax; "
          "only when named)", run_peers, peers.render_markdown, headline=headlines.peers, output=peers_name, page="peers",
          opt_in=True),
    Stage("posture", "posture_trap.py: the release (and --candidates, --brax-ppo) on high targets from the elbow-up "
          "posture and from rest", run_posture, posture_trap.render_markdown, headline=headlines.posture, output=posture_name,
          page="posture"),
    Stage("following", "following.py: the release (and --candidates) following gliding and jumping targets on MJX",
          run_following, following.render_markdown, output=following_name, page="posture"),
    Stage("broad", "imu_broad.py: orientation error on BROAD trials (--broad-dir; extras: imu, reference)", run_broad,
          imu_broad.render_markdown, headline=headlines.broad, page="broad"),
)

PAGES: dict[str, Page] = {
    "env": Page("Environment throughput", "the MJX env step at 256 to 65,536 envs, its options, profile and linear "
                "algebra, against classic MuJoCo"),
    "throughput": Page("Train-step throughput", "env steps/s and gradient updates/s of the whole training iteration"),
    "compile": Page("Compile time", "what train.py compiles before its first step, cold and warm, and the compile levers"),
    "success": Page("Wall-clock to 0.95", "train.py's defaults to 0.95 reached and held, SAN and MLP, and the "
                    "evaluate.py check on fresh targets"),
    "recipe": Page("The FastTD3-style recipe", "train.py to 0.95 from start to exit: the defaults against the recipe, "
                   "TF32 networks and Triton GEMMs off"),
    "peers": Page("Peers: Brax PPO and SAC", "time to 0.95 on the same task, card and scoring"),
    "baseline": Page("Stable-Baselines3 TD3", "the PyTorch baseline on classic MuJoCo, its env step and its host"),
    "exec": Page("Execution time per action", "the SAN at batch 1 in numpy and JAX"),
    "scan": Page("Scans", "many training runs as one vmapped program: time against one run"),
    "energy": Page("Energy proxy", "firing rates, synaptic operations and the energy per action of the released SAN"),
    "imu": Page("IMU replay", "the released SAN following a synthetic IMU stream, and the release's margin targets"),
    "broad": Page("Orientation on BROAD", "the IMU filter's orientation error on recorded trials"),
    "posture": Page("The elbow-up posture", "why IMU holds fail at high targets, and the candidates trained against it"),
    "sim2sim": Page("Sim to sim", "the released SAN on MJX and classic MuJoCo on identical episodes"),
}
