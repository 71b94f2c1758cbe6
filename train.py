#!/usr/bin/env python3
"""Train a spiking actor network (or the MLP baseline) with TD3 on the MJX reacher.

    python train.py --num-envs 256                 # the GPU run
    python train.py --resume runs/snn_seed0        # continue a run from its last checkpoint
    python train.py --sweep "seed=0,1,2 actor_lr=1e-4,3e-4"   # one vmapped scan

Every field of snntd3_jax.config.TrainConfig is an option (underscores become dashes).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from snntd3_jax.config import LOOP_MODES, START_POSES, TARGET_ELEVATIONS, TARGET_MOTIONS, TrainConfig

CHOICES = {"actor": ("snn", "mlp"), "reset": ("zero", "subtract"), "delay_loop": LOOP_MODES, "time_loop": LOOP_MODES,
           "target_motion": TARGET_MOTIONS, "target_elevation": TARGET_ELEVATIONS, "start_poses": START_POSES}


def _bool(text: str) -> bool:
    """'true'/'false' (also 1/0, yes/no) for the config's on/off fields."""
    value = text.strip().lower()
    if value in ("true", "1", "yes", "on"):
        return True
    if value in ("false", "0", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False
    )
    docs = TrainConfig.field_docs()
    for field in dataclasses.fields(TrainConfig):
        kind = {"int": int, "float": float, "str": str, "bool": _bool}[field.type if isinstance(field.type, str) else field.type.__name__]
        parser.add_argument(
            "--" + field.name.replace("_", "-"),
            type=kind,
            default=None,
            choices=CHOICES.get(field.name),
            metavar=None if field.name in CHOICES else ("BOOL" if kind is _bool else field.name.upper()),
            help=f"{docs.get(field.name, '')} (default: {field.default})",
        )
    parser.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<actor>_seed<seed>)")
    parser.add_argument("--resume", type=Path, default=None, metavar="DIR",
                        help="continue the run in DIR from its latest checkpoint (its config.json; options given here override it)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the earlier run in --out (its checkpoints, logs and policies); "
                             "without it a run directory that holds a run is refused")
    parser.add_argument("--sweep", type=str, default=None, metavar='"KEY=V1,V2 ..."',
                        help="train the cartesian product of the listed values as one vmapped program (see snntd3_jax.training.sweep)")
    parser.add_argument("--devices", type=int, default=None, metavar="N",
                        help="devices to spread the envs and each replayed batch over (default: all local devices; "
                             "--num-envs and --batch-size are totals); several hosts: see docs/multi_gpu.md")
    parser.add_argument("--no-compile-cache", action="store_true", help="do not use the persistent XLA compilation cache")
    parser.add_argument("--executable-cache", action="store_true",
                        help="keep the compiled programs in your own cache folder and load them on a warm start, "
                             "skipping tracing and lowering (one device; the files are pickles signed with a key "
                             "only you can read: never copy them from anyone else)")
    return parser


def check_run_dir(run_dir: Path, *, fresh: bool, overwrite: bool) -> str | None:
    """Why ``run_dir`` cannot take this run (one line), or None. A fresh run refuses a directory
    that holds an earlier run unless ``overwrite``; the directory is created here, so a path that
    cannot be one fails before anything compiles."""
    from snntd3_jax.training.driver import earlier_run
    from snntd3_jax.cli.paths import folder_problem

    found = earlier_run(run_dir) if fresh and run_dir.is_dir() else []
    if found and not overwrite:
        return (f"{run_dir} already holds a run ({', '.join(found)}): --resume {run_dir} continues it, "
                f"--overwrite replaces it, or choose another --out")
    problem = folder_problem(run_dir)
    return f"run directory: {problem}" if problem else None


def option_overrides(args: argparse.Namespace) -> dict:
    """The TrainConfig fields that the parsed options set (the ones given on the command line)."""
    return {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig) if getattr(args, f.name) is not None}


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    overrides = option_overrides(args)
    if args.resume is not None:
        from snntd3_jax.training.checkpoints import read_config

        base = read_config(args.resume / "config.json")
        return dataclasses.replace(base, **overrides)
    return TrainConfig(**overrides)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from snntd3_jax.training.checkpoints import CheckpointError

    try:
        config = config_from_args(args)
    except (ValueError, CheckpointError) as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2

    from snntd3_jax.training import runtime, sharding

    sharding.initialize_distributed()  # a no-op unless a multi-host launch is detected
    try:
        runtime.configure(config.matmul_precision, compilation_cache=not args.no_compile_cache,
                          triton_gemm=config.triton_gemm)
    except ValueError as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    from snntd3_jax.training.driver import TrainingDiverged, run_training

    if args.sweep is not None:
        from snntd3_jax.training.sweep import SweepError, run_sweep

        out = args.out or Path("runs") / f"sweep_{config.actor}"
        problem = check_run_dir(out, fresh=False, overwrite=False)
        if problem:
            print(f"train.py: error: {problem}", file=sys.stderr)
            return 2
        try:
            run_sweep(config, args.sweep, out)
        except SweepError as err:
            print(f"train.py: error: {err}", file=sys.stderr)
            return 2
        return 0

    run_dir = args.resume or args.out or Path("runs") / f"{config.actor}_seed{config.seed}"
    import jax

    if jax.process_index() == 0:  # with several hosts, the one that writes the run's files
        problem = check_run_dir(run_dir, fresh=args.resume is None, overwrite=args.overwrite)
        if problem:
            print(f"train.py: error: {problem}", file=sys.stderr)
            return 2
        if args.overwrite and args.resume is None:
            from snntd3_jax.training.driver import clear_run

            clear_run(run_dir)
    executables = None
    if args.executable_cache:
        from snntd3_jax.training.exec_cache import ExecutableCache

        try:
            executables = ExecutableCache()
        except OSError as err:
            print(f"train.py: {err}", file=sys.stderr)
    try:
        summary = run_training(config, run_dir, resume=args.resume is not None, devices=args.devices,
                               executable_cache=executables)
    except TrainingDiverged as err:
        print(f"train.py: training stopped: {err}", file=sys.stderr)
        return 3
    except (CheckpointError, ValueError) as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
