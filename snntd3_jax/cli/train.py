"""``train.py``: train a spiking actor network (or the MLP baseline) with TD3 on the MJX reacher.

    python train.py --num-envs 256                 # the GPU run
    python train.py --preset fast                  # the recommended recipe (benchmarks/pages/recipe.md)
    python train.py --resume runs/snn_seed0        # continue a run from its last checkpoint
    python train.py --sweep "seed=0,1,2 actor_lr=1e-4,3e-4"   # one vmapped scan

Every field of snntd3_jax.config.TrainConfig is an option (underscores become dashes),
grouped in --help by the config's sections.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from concurrent.futures import Future
from pathlib import Path
from typing import NoReturn

from snntd3_jax.cli.parsing import OneLineParser, in_range, parse_bool, parse_number
from snntd3_jax.config import INT32_MAX, PRESETS, SECTIONS, TRACED, TrainConfig, scaled_to_envs

# the sections as --help shows them, each with what its role means for a user
SECTION_TITLES = {
    "env": "environment",
    "network": "networks",
    "td3": "TD3 (fixed: changes the compiled program)",
    "hyper": "hyperparameters (traced: a --sweep vmaps them)",
    "program": "programs (compile and precision)",
    "run": "run (seed, length, stopping, evaluation and checkpoint cadence)",
}
PROG = "train.py"


METAVARS = {"int": "N", "float": "X", "str": "TEXT", "bool": "BOOL"}


def _kind(field: dataclasses.Field) -> str:
    return field.type if isinstance(field.type, str) else field.type.__name__


def _option_type(field: dataclasses.Field):
    return {"int": parse_number(int), "float": parse_number(float), "str": str, "bool": parse_bool}[_kind(field)]


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                     allow_abbrev=False, usage="%(prog)s [--preset NAME] [OPTION VALUE ...] [--out DIR]")
    for name, section in SECTIONS.items():
        group = parser.add_argument_group(SECTION_TITLES[name])
        docs = section.field_docs()
        for field in dataclasses.fields(section):
            kind = _option_type(field)
            choices = section.CHOICES.get(field.name)
            group.add_argument(
                "--" + field.name.replace("_", "-"), type=kind, default=None, choices=choices,
                metavar=None if choices else METAVARS[_kind(field)],
                help=f"{docs.get(field.name, '')} (default: {field.default})",
            )
    run = parser.add_argument_group("the run's files and devices")
    run.add_argument("--preset", choices=sorted(PRESETS), default=None,
                     help="start from a named recipe; options given beside it win ("
                          + "; ".join(f"{k}: {_describe(v)}" for k, v in PRESETS.items()) + ")")
    run.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<actor>_seed<seed>)")
    run.add_argument("--resume", type=Path, default=None, metavar="DIR",
                     help="continue the run in DIR from its latest checkpoint (its config.json; options given here override it)")
    run.add_argument("--overwrite", action="store_true",
                     help="replace the earlier run in --out (its checkpoints, logs and policies); "
                          "without it a run directory that holds a run is refused")
    run.add_argument("--sweep", type=str, default=None, metavar='"KEY=V1,V2 ..."',
                     help="train the cartesian product of the listed values as one vmapped program (see snntd3_jax.training.sweep)")
    run.add_argument("--devices", type=in_range(int, 1, INT32_MAX), default=None, metavar="N",
                     help="devices to spread the envs and each replayed batch over (default: all local devices; "
                          "--num-envs and --batch-size are totals); several hosts: see docs/multi_gpu.md")
    run.add_argument("--no-compile-cache", action="store_true", help="do not use the persistent XLA compilation cache")
    run.add_argument("--executable-cache", action="store_true",
                     help="keep the compiled programs in your own cache folder and load them on a warm start, "
                          "skipping tracing and lowering (one device; the files are pickles signed with a key "
                          "only you can read: never copy them from anyone else)")
    return parser


def _describe(values: dict) -> str:
    return " ".join(f"--{k.replace('_', '-')} {str(v).lower() if isinstance(v, bool) else v}" for k, v in values.items())


def option_overrides(args: argparse.Namespace) -> dict:
    """The config fields that the parsed options set: a preset's, then those given on the command line.
    A ``--num-envs`` given there scales the batch, the updates per iteration and the chunk that
    neither sets (``scaled_to_envs``), so that ``--num-envs 256`` keeps the recipe's replay ratio."""
    given = {name: getattr(args, name) for name in TrainConfig().flat() if getattr(args, name, None) is not None}
    fields = {**PRESETS.get(getattr(args, "preset", None), {}), **given}
    return scaled_to_envs(fields) if "num_envs" in given else fields


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The run's config: the options over the defaults, or over the resumed run's config.json."""
    overrides = option_overrides(args)
    if args.resume is not None:
        from snntd3_jax.checkpoints import read_config

        return read_config(args.resume / "config.json").replace(**overrides)
    return TrainConfig.from_flat(overrides)


def check_run_dir(run_dir: Path, *, fresh: bool, overwrite: bool) -> str | None:
    """Why ``run_dir`` cannot take this run (one line), or None. A fresh run refuses a directory
    that holds an earlier run unless ``overwrite``; the directory is created here, so a path that
    cannot be one fails before anything compiles."""
    from snntd3_jax.paths import folder_problem
    from snntd3_jax.training.run_dir import earlier_run

    found = earlier_run(run_dir) if fresh and run_dir.is_dir() else []
    if found and not overwrite:
        return (f"{run_dir} already holds a run ({', '.join(found)}): --resume {run_dir} continues it, "
                f"--overwrite replaces it, or choose another --out")
    problem = folder_problem(run_dir)
    return f"run directory: {problem}" if problem else None


def _error(message: str, code: int = 2) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from snntd3_jax.files import CheckpointError

    try:
        config = config_from_args(args)
    except (ValueError, CheckpointError) as err:
        return _error(str(err))
    from snntd3_jax.training import runtime, sharding

    sharding.initialize_distributed()  # a no-op unless a multi-host launch is detected
    try:
        runtime.configure_for(config.program, compilation_cache=not args.no_compile_cache)
    except ValueError as err:
        return _error(str(err))
    problem = size_problem(config, args, start_backend())
    if problem:
        return _error(problem)
    if args.sweep is not None:
        return _sweep(config, args)
    return _train(config, args)


def start_backend() -> Future:
    """Starts JAX's backend (on a GPU: the driver, the context, the libraries, seconds) in a
    thread, so that it overlaps the imports of the run's modules (MJX, flax, optax, orbax) that
    follow on this thread, and runs one tiny compiled computation there, so that the device's
    first program (its memory pool, XLA's compiler pipeline) is not the run's; the future gives
    ``jax.devices()`` or the error that stopped either. The XLA flags are set by then
    (``runtime.configure``)."""
    import threading

    import jax

    started: Future = Future()

    def start() -> None:
        try:
            devices = jax.devices()
            jax.block_until_ready(jax.jit(lambda x: x + 1)(jax.device_put(0.0, jax.local_devices()[0])))
            started.set_result(devices)
        except Exception as err:  # reported by the main thread, in one line
            started.set_exception(err)

    threading.Thread(target=start, name="snntd3-backend-start", daemon=True).start()
    return started


def exit_process(code: int | None) -> NoReturn:
    """Ends ``train.py``'s process with ``code`` once ``main`` has returned: the streams flushed,
    then ``os._exit``, which skips the interpreter's teardown of JAX's backend, its compiled
    programs and the thread pools (about 0.9 s after a tiny run on 2 CPU cores; a GPU's context
    too). The run's files are all closed by then. A process of a multi-host run exits the usual
    way, so that JAX's distributed client shuts down."""
    import jax

    if jax.distributed.is_initialized():
        sys.exit(code)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code or 0)


def size_problem(config: TrainConfig, args: argparse.Namespace, backend: Future | None = None) -> str | None:
    """Why the run cannot start or fit its devices (one line), or None; known before anything
    compiles. ``backend`` is ``start_backend()``'s future, if it was started."""
    import jax

    from snntd3_jax.files import first_line
    from snntd3_jax.training.budget import memory_problem
    from snntd3_jax.training.sweep import SweepError, key_role, parse_sweep

    try:
        devices = backend.result() if backend is not None else jax.devices()
    except Exception as err:  # jax raises RuntimeError, or an AssertionError after an earlier failed start
        platforms = os.environ.get("JAX_PLATFORMS")
        return (f"JAX could not start its backend ({first_line(err) or type(err).__name__}"
                f"{f'; JAX_PLATFORMS={platforms}' if platforms else ''})")
    available = len(devices)
    if args.devices is not None and args.devices > available:
        return f"--devices {args.devices}: only {available} {devices[0].platform} device(s) exist"
    members = 1
    if args.sweep is not None:
        try:
            sweep = parse_sweep(args.sweep)
        except SweepError as err:
            return str(err)
        for key, values in sweep.items():  # vmapped keys run at once; the others one group after another
            members *= len(values) if key_role(key) == TRACED else 1
    return memory_problem(config, devices=args.devices or (1 if args.sweep else available), members=members)


def _sweep(config: TrainConfig, args: argparse.Namespace) -> int:
    from snntd3_jax.training.sweep import SweepError, run_sweep

    out = args.out or Path("runs") / f"sweep_{config.network.actor}"
    problem = check_run_dir(out, fresh=False, overwrite=False)
    if problem:
        return _error(problem)
    try:
        run_sweep(config, args.sweep, out)
    except SweepError as err:
        return _error(str(err))
    return 0


def _train(config: TrainConfig, args: argparse.Namespace) -> int:
    import jax

    from snntd3_jax.files import CheckpointError, WriteFailed
    from snntd3_jax.training.run_dir import TrainingDiverged, clear_run, run_training

    run_dir = args.resume or args.out or Path("runs") / f"{config.network.actor}_seed{config.run.seed}"
    if jax.process_index() == 0:  # with several hosts, the one that writes the run's files
        problem = check_run_dir(run_dir, fresh=args.resume is None, overwrite=args.overwrite)
        if problem:
            return _error(problem)
        if args.overwrite and args.resume is None:
            clear_run(run_dir)
    executables = None
    if args.executable_cache:
        from snntd3_jax.training.exec_cache import ExecutableCache

        try:
            executables = ExecutableCache()
        except OSError as err:
            print(f"{PROG}: {err}", file=sys.stderr)
    try:
        summary = run_training(config, run_dir, resume=args.resume is not None, devices=args.devices,
                               executable_cache=executables)
    except (TrainingDiverged, WriteFailed) as err:
        print(f"{PROG}: training stopped: {err}", file=sys.stderr)
        return 3
    except (CheckpointError, ValueError) as err:
        return _error(str(err))
    _print_summary(summary)
    return 0


def _print_summary(summary: dict) -> None:
    last = summary["last_eval"] or {}
    print(
        f"done: {summary['env_steps']:,} env steps in {summary['wall_s']:.0f}s "
        f"(compile {summary['compile_s']:.0f}s); last evaluation: reached {last.get('reached_rate', float('nan')):.3f}, "
        f"held {last.get('held_rate', float('nan')):.3f} on {last.get('episodes', 0)} targets; "
        f"policy in {Path(summary['run_dir']) / 'policy'}"
    )
    best = summary.get("best_eval")
    if best and best["chunk"] != last.get("chunk"):
        print(f"best evaluation: chunk {best['chunk']} ({best['env_steps']:,} env steps), reached {best['reached_rate']:.3f}, "
              f"held {best['held_rate']:.3f}; its policy in {Path(summary['run_dir']) / 'policy_best'}")
