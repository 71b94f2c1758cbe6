"""A training run kept in a directory: its config, log, checkpoints, policies and summary.

``run_training(config, run_dir)`` is what ``train.py`` does: compile the programs for one
device or a mesh (``programs.compile_programs``), start from a fresh state or the latest
checkpoint, and run the driver (``driver.run``) with the hooks that write the directory:

    config.json         the config (written first)
    log.csv             a row per chunk (tensorboard/ too, as TensorBoard events)
    checkpoints/<N>/    the full training state every checkpoint_every(_s), and the last chunk
    policy_best/        the actor of the best evaluation so far
    policy/             the actor at the end
    damaged_checkpoints/  steps a resumed run found damaged, moved out of its way
    summary.json        timings, the evaluations, the first success (written last)
    learning_curve.png  return and success rates against env steps
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from snntd3_jax.checkpoints import DAMAGED, RunCheckpoints, write_config
from snntd3_jax.config import TrainConfig
from snntd3_jax.files import WriteFailed, first_line, jsonable, write_text_atomic
from snntd3_jax.training import runtime, sharding
from snntd3_jax.training.driver import Hook, Run, run, timed
from snntd3_jax.training.hooks import (Background, BestPolicy, Checkpointer, CsvLog, DivergenceCheck, Evaluator,
                                       Progress, TrainingDiverged, write_policy)
from snntd3_jax.training.programs import BackgroundProgram, DeviceMesh, OneDevice, compile_programs
from snntd3_jax.training.tfevents import EventWriter
from snntd3_jax.training.trainer import make_train

# summary.json's clocked parts of a run's wall clock; what is in none of them is its unclocked_s
CLOCKED = ("setup_s", "prepare_s", "compile_s", "init_s", "train_s", "eval_s", "write_s", "hooks_s")
BEST_POLICY = "policy_best"  # the actor of the best evaluation so far, beside policy/ (the last one)
# What a run writes into its directory; ``earlier_run`` and ``clear_run`` look for these alone.
RUN_OUTPUTS = ("config.json", "log.csv", "summary.json", "learning_curve.png", "checkpoints", "tensorboard",
               "policy", BEST_POLICY, DAMAGED)


def earlier_run(run_dir: str | Path) -> list[str]:
    """The outputs of an earlier run in ``run_dir`` that a fresh run would overwrite or mix with."""
    return [name for name in RUN_OUTPUTS if (Path(run_dir) / name).exists()]


def clear_run(run_dir: str | Path) -> None:
    """Removes an earlier run's outputs (and nothing else) from ``run_dir``, so that no stale
    checkpoint outlives it for a later ``--resume`` to pick up."""
    for name in earlier_run(run_dir):
        path = Path(run_dir) / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()


class CurvePlot(Hook):
    """At the end, ``learning_curve.png`` from the finished log.csv, drawn on the background
    thread while the hooks after this one write the last checkpoint and the final policy;
    ``RunFiles`` waits for it before the summary, so the figure is on disk when the summary says
    the run ended."""

    def __init__(self, run_dir: Path, background: Background):
        self.run_dir, self.background = run_dir, background

    def finish(self, run_: Run) -> None:
        self.background.submit(plot_curve, self.run_dir)


class RunFiles(Hook):
    """At the end: the final policy and, once the background writes (the learning curve among
    them) and the last checkpoint (started by ``checkpointer``, written by orbax meanwhile) are
    done, the summary."""

    def __init__(self, run_dir: Path, background: Background, checkpointer: Checkpointer | None = None):
        self.run_dir, self.background, self.checkpointer = run_dir, background, checkpointer
        self.summary: dict[str, Any] | None = None

    def start(self, run_: Run) -> None:
        self.fresh = run_.chunk == 0  # a resumed run's totals include the earlier processes'

    def finish(self, run_: Run) -> None:
        start = time.perf_counter()
        meta = run_.meta
        summary = {
            "run_dir": str(self.run_dir),
            "device": jax.devices()[0].device_kind,
            "chunks": run_.chunk,
            "env_steps": int(run_.state.env_steps),
            "compile_s": meta["compile_s"],
            # the evaluation's compile, in a background thread (ProgramConfig.eval_compile); a
            # first evaluation that waited for it counts the wait in eval_s
            "eval_compile_s": getattr(run_.programs.evaluate, "compile_s", None),
            "train_s": meta["train_s"],
            "eval_s": meta.get("eval_s", 0.0),
            "wall_s": run_.wall_s(),
            **run_.phases,
            "finished": run_.chunk >= run_.config.total_chunks or meta["first_success"] is not None,
            "stop_reason": run_.stop_reason,
            "last_eval": meta["evals"][-1] if meta["evals"] else None,
            "first_success": meta["first_success"],
            "best_eval": meta.get("best_eval"),
        }
        write_policy(self.run_dir / "policy", run_.config, run_.policy_params(), info={"trained": summary})
        self.background.close()  # TensorBoard's queued events and the learning curve, before the summary says the run ended
        if self.checkpointer is not None:
            self.checkpointer.complete()
        summary["write_s"] = run_.phases.get("write_s", 0.0) + time.perf_counter() - start
        summary["wall_s"] = run_.wall_s()
        summary["hooks_s_each"] = dict(run_.hook_seconds)
        # the run's wall clock in none of its clocked parts (none for a resumed run)
        summary["unclocked_s"] = summary["wall_s"] - sum(summary.get(k) or 0.0 for k in CLOCKED) if self.fresh else None
        # the run's clock on the host's: what a process timed from outside spent before and after it
        summary["ended_unix"] = time.time()
        summary["started_unix"] = summary["ended_unix"] - summary["wall_s"]
        write_text_atomic(self.run_dir / "summary.json", json.dumps(jsonable(summary), indent=2) + "\n")
        self.summary = summary


def run_training(config: TrainConfig, run_dir: str | Path, resume: bool = False, echo: Callable[[str], None] = print,
                 max_chunks: int | None = None, devices: int | None = None, executable_cache: Any = None,
                 tensorboard: Callable[[Path], Any] = EventWriter) -> dict[str, Any]:
    """Trains ``config`` into ``run_dir``; returns the summary also written to summary.json.

    ``resume`` continues from the newest checkpoint of ``run_dir`` whose files match their
    checksums (newer ones that do not are moved to damaged_checkpoints/, each said in a line;
    CheckpointError when none does). ``max_chunks`` stops after that many chunks in this call
    (tests use it to simulate an interruption). ``devices`` (default: all) spreads the envs over
    a device mesh and splits each replayed batch, so that the gradients are averaged across
    devices (docs/multi_gpu.md); ``num_envs`` and ``batch_size`` are totals.
    ``executable_cache`` (one device only) loads the compiled programs from it when it has them
    and stores them when it has not. A file that cannot be written (a full disk) stops the run
    with ``WriteFailed``, one line that says which checkpoint survives.
    """
    wall_start = time.perf_counter()
    runtime.set_triton_gemm(config.program.triton_gemm)  # before the backend starts, or a one-line error
    run_dir = Path(run_dir).resolve()
    primary = jax.process_index() == 0  # with several hosts only process 0 writes logs and files
    checkpoints, background = None, Background()
    checkpointer = None
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        if primary:
            write_config(run_dir, config)
        checkpoints = RunCheckpoints(run_dir)
        resume_step = _resume_step(checkpoints, config, echo) if resume else None
        trainer, hp, key = make_train(config), config.hyperparams(), jax.random.PRNGKey(config.run.seed)
        if primary:
            background.submit(_import_plotting)  # while the programs compile
        mesh = sharding.make_mesh(devices)
        placement = DeviceMesh(mesh) if mesh.devices.size > 1 else OneDevice()
        if isinstance(placement, DeviceMesh) and executable_cache is not None:
            echo(f"executable cache: not used with {mesh.devices.size} devices (one device only)")
            executable_cache = None
        phases = {"setup_s": time.perf_counter() - wall_start, "init_s": 0.0, "write_s": 0.0}
        start = time.perf_counter()
        programs = compile_programs(trainer, placement, key=key, hp=hp, cache=executable_cache, echo=echo)
        # compile_programs' time beyond its compile: the shapes traced before, the executables stored after
        phases["prepare_s"] = time.perf_counter() - start - programs.compile_s
        with timed(phases, "init_s"):
            state = jax.block_until_ready(programs.init(key, hp))
        meta: dict[str, Any] = {}
        if resume_step is not None:
            state, meta = checkpoints.restore(state, resume_step, check=False)  # checked by _resume_step
            state = programs.place(state)
            echo(f"resumed {run_dir} at chunk {meta['chunk']} ({int(state.env_steps):,} env steps)")
        meta["compile_s"] = meta.get("compile_s", 0.0) + programs.compile_s
        compiled = "reused the programs compiled earlier in this process" if programs.reused else \
            f"compiled in {programs.compile_s:.1f}s" + \
            (" (the evaluation compiles beside the first chunks)" if isinstance(programs.evaluate, BackgroundProgram)
             and not programs.evaluate.ready else "")
        echo(f"{config.network.actor} actor, {config.env.num_envs} envs, {config.total_chunks} chunks of "
             f"{config.program.iters_per_chunk} iterations x {config.td3.updates_per_iter} updates; {compiled} "
             f"on {mesh.devices.size} x {jax.devices()[0].device_kind}")
        hooks, files = _hooks(run_dir, checkpoints, resume, primary, background, tensorboard)
        checkpointer = next((h for h in hooks if isinstance(h, Checkpointer)), None)
        run(programs, state, hooks, config, hp=hp, meta=meta, echo=echo, max_chunks=max_chunks,
            wall_start=wall_start, phases=phases)
        return files.summary if files is not None else {}
    except (OSError, WriteFailed) as err:
        saved = checkpointer.saved_chunk if checkpointer is not None else resume_step
        survivor = (f"the last good checkpoint is chunk {saved}: --resume {run_dir} continues from it"
                    if saved else "no checkpoint was written yet")
        raise WriteFailed(f"{first_line(err)}; {survivor}") from None
    finally:
        background.close(check=False)  # after an error: finish what was queued; the error in flight is raised
        if checkpoints is not None:
            checkpoints.close()


def _resume_step(checkpoints: RunCheckpoints, config: TrainConfig, echo: Callable[[str], None]) -> int | None:
    """The step a resumed run starts from: the newest whose files match their checksums, with the
    newer ones that do not moved aside (None: no checkpoint, a fresh start). Runs before anything
    compiles, so that a run with no good checkpoint is refused at once. Says which fields of
    ``config`` differ from those the step was trained with (options given on resuming, or a
    config.json changed since)."""
    if not checkpoints.steps():
        echo(f"no checkpoint in {checkpoints.run_dir}; starting fresh")
        return None
    step, _, damaged = checkpoints.newest_good_step(echo)
    checkpoints.set_aside(damaged, echo)
    trained = checkpoints.trained_config(step)
    if trained is not None and trained != config:
        before, after = trained.flat(), config.flat()
        changed = ", ".join(f"{k} {before[k]!r} -> {after[k]!r}" for k in before if before[k] != after[k])
        echo(f"resuming with a config that differs from the one checkpoint {step} was trained with: {changed}")
    return step


def _hooks(run_dir: Path, checkpoints: RunCheckpoints, resume: bool, primary: bool, background: Background,
           tensorboard) -> tuple[list[Hook], Any]:
    """The hooks of a run in ``run_dir``, in the order they run, and the one that writes the summary."""
    if not primary:  # another host of a multi-host run: its part of every program and of orbax's collective saves
        return [DivergenceCheck(run_dir), Evaluator(), Checkpointer(checkpoints)], None
    checkpointer = Checkpointer(checkpoints, defer_last=True)  # the summary's writer waits for the last one
    files = RunFiles(run_dir, background, checkpointer)
    hooks = [DivergenceCheck(run_dir), Evaluator(), BestPolicy(run_dir / BEST_POLICY),
             CsvLog(run_dir, resume, background, tensorboard), CurvePlot(run_dir, background), Progress(run_dir),
             checkpointer, files]
    return hooks, files


def plot_curve(run_dir: Path) -> None:
    """learning_curve.png from log.csv: training return and success rates against env steps."""
    from matplotlib.figure import Figure  # no pyplot: a figure of its own, drawn by Agg

    with open(run_dir / "log.csv") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    steps = np.array([float(r["env_steps"]) for r in rows]) / 1e6
    fig = Figure(figsize=(11, 4))
    ax_return, ax_success = fig.subplots(1, 2)
    ax_return.plot(steps, [float(r["episode_return"]) for r in rows])
    ax_return.set(xlabel="env steps (millions)", ylabel="episode return (training episodes)")
    for name, style in (("reached_rate", "-"), ("held_rate", "--")):
        ax_success.plot(steps, [float(r[name]) for r in rows], style, label=f"train {name[:-5]}")
    evals = [r for r in rows if r["eval_reached_rate"] != ""]
    if evals:
        eval_steps = np.array([float(r["env_steps"]) for r in evals]) / 1e6
        ax_success.plot(eval_steps, [float(r["eval_reached_rate"]) for r in evals], "o-", label="eval reached")
        ax_success.plot(eval_steps, [float(r["eval_held_rate"]) for r in evals], "s--", label="eval held")
    ax_success.axhline(0.95, color="grey", lw=0.8)
    ax_success.set(xlabel="env steps (millions)", ylabel="success rate at the radius", ylim=(0, 1.02))
    ax_success.legend(loc="lower right")
    fig.tight_layout()
    path = run_dir / "learning_curve.png"
    partial = path.with_name(f".{path.name}.partial")  # a reader sees the old figure or the new one
    fig.savefig(partial, dpi=110, format="png")
    os.replace(partial, path)


def _import_plotting() -> None:
    """Imports matplotlib's figure and Agg canvas (about 1 s) while the programs compile, so the
    learning curve at the end of the run costs only its drawing. A failed import is left for
    the plot itself to report."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError:
        pass


__all__ = ["BEST_POLICY", "RUN_OUTPUTS", "TrainingDiverged", "clear_run", "earlier_run", "plot_curve", "run_training"]
