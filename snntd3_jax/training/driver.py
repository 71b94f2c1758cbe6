"""The host side of a training run: compile, run chunks, log, evaluate, checkpoint.

The host never touches the hot loop: each call runs ``iters_per_chunk`` iterations on the
device, and between calls the host reads a few scalars, prints a progress line, appends to
``log.csv`` (and TensorBoard where it is installed), evaluates every ``eval_every`` chunks,
and checkpoints after ``checkpoint_every`` chunks or ``checkpoint_every_s`` seconds. Each
evaluation that beats the earlier ones (the lower of its reached and held rates, then held)
rewrites ``policy_best/``; evaluations draw fresh targets each time, so a fresh-seed
``evaluate.py`` is the honest figure for it. A non-finite loss or parameter stops the run
before anything is written, so the last checkpoint stays the last good one. Ctrl-C finishes
the chunk in flight, checkpoints and exits; a second Ctrl-C aborts.
"""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
import signal
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable, Iterator

import jax
import numpy as np

from snntd3_jax.training import runtime, sharding
from snntd3_jax.training.checkpoints import RunCheckpoints, export_policy, jsonable, write_config
from snntd3_jax.config import TrainConfig
from snntd3_jax.training.trainer import ChunkMetrics, make_train

EVAL_SEED_OFFSET = 1_000_003  # evaluation keys never coincide with a training seed's
CONFIRM_FOLD = 1  # a confirming evaluation's key: the evaluation's own, folded with this
BEST_POLICY = "policy_best"  # the actor of the best evaluation so far, beside policy/ (the last one)


# What a run writes into its directory; ``earlier_run`` and ``clear_run`` look for these alone.
RUN_OUTPUTS = ("config.json", "log.csv", "summary.json", "learning_curve.png", "checkpoints", "tensorboard",
               "policy", BEST_POLICY)


def earlier_run(run_dir: str | Path) -> list[str]:
    """The outputs of an earlier run in ``run_dir`` that a fresh run would overwrite or mix with."""
    return [name for name in RUN_OUTPUTS if (Path(run_dir) / name).exists()]


def clear_run(run_dir: str | Path) -> None:
    """Removes an earlier run's outputs (and nothing else) from ``run_dir``, so that no stale
    checkpoint outlives it for a later ``--resume`` to pick up."""
    for name in earlier_run(run_dir):
        path = Path(run_dir) / name
        shutil.rmtree(path) if path.is_dir() else path.unlink()


class TrainingDiverged(RuntimeError):
    """A non-finite loss or parameter; the message says where and which checkpoint survives."""


LOG_FIELDS = (
    "chunk", "env_steps", "wall_s", "train_s", "env_steps_per_s", "updates_per_s", "critic_loss", "actor_loss",
    "q_mean", "episodes", "episode_return", "reached_rate", "held_rate", "final_distance_mm",
    "eval_reached_rate", "eval_held_rate", "eval_final_distance_mm",
)


class _Background:
    """One worker thread for a run's slow writes that the loop need not wait for (TensorBoard
    events; not orbax, whose saves must not overlap), done in the order given. A write that
    failed raises on the loop's thread at the next ``submit`` or at ``close``, so no error is lost."""

    def __init__(self):
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="snntd3-writes")
        self.pending: list[Future] = []

    def submit(self, fn: Callable[..., Any], *args) -> Future:
        self.raise_failed()
        future = self.pool.submit(fn, *args)
        self.pending.append(future)
        return future

    def raise_failed(self) -> None:
        """Raises the first failed write among those done; forgets the ones that succeeded."""
        running = []
        for future in self.pending:
            if not future.done():
                running.append(future)
            elif future.exception() is not None:
                raise future.exception()
        self.pending = running

    def close(self, check: bool = True) -> None:
        """Waits for every write; ``check`` raises the first that failed."""
        self.pool.shutdown(wait=True)
        if check:
            self.raise_failed()


class _Logger:
    """CSV log, optional TensorBoard events and the printed progress line. TensorBoard (whose
    import can take seconds: torch) is opened and written on the background thread."""

    def __init__(self, run_dir: Path, append: bool, echo: Callable[[str], None], background: _Background):
        self.path = run_dir / "log.csv"
        new = not (append and self.path.is_file())
        self.file = open(self.path, "w" if new else "a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=LOG_FIELDS, extrasaction="ignore")
        if new:
            self.writer.writeheader()
        self.echo = echo
        self.background = background
        self.tensorboard = background.submit(_tensorboard_writer, run_dir / "tensorboard")

    def row(self, row: dict[str, Any]) -> None:
        self.writer.writerow(row)
        self.file.flush()
        scalars = {key: float(value) for key, value in row.items()
                   if key not in ("chunk", "env_steps") and value not in ("", None)}
        self.background.submit(self._tensorboard_row, scalars, int(row["env_steps"]))

    def _tensorboard_row(self, scalars: dict[str, float], step: int) -> None:
        writer = self.tensorboard.result()
        if writer is not None:
            for key, value in scalars.items():
                writer.add_scalar(key, value, step)

    def close(self) -> None:
        """Closes the CSV now and TensorBoard after the writes queued before it."""
        self.file.close()
        self.background.submit(self._close_tensorboard)

    def _close_tensorboard(self) -> None:
        writer = self.tensorboard.result()
        if writer is not None:
            writer.close()


def _tensorboard_writer(path: Path):
    for module in ("torch.utils.tensorboard", "tensorboardX"):
        try:
            writer_cls = __import__(module, fromlist=["SummaryWriter"]).SummaryWriter
            return writer_cls(str(path))
        except Exception:  # not installed, or installed without tensorboard
            continue
    return None


def _progress_line(config: TrainConfig, chunk: int, row: dict[str, Any]) -> str:
    eval_part = ""
    if row.get("eval_reached_rate", "") != "":
        eval_part = f" | eval reached {row['eval_reached_rate']:.3f} held {row['eval_held_rate']:.3f}"
    if row["episodes"]:
        train_part = f"return {row['episode_return']:8.1f} reached {row['reached_rate']:.3f} held {row['held_rate']:.3f}"
    else:
        train_part = "no episode ended in this chunk".ljust(46)
    return (
        f"[{chunk:>4}/{config.total_chunks}] {row['env_steps']:>12,} steps "
        f"{row['env_steps_per_s'] / 1e3:7.1f}k steps/s {row['updates_per_s']:7.0f} upd/s "
        f"{train_part}{eval_part} ({row['wall_s']:.0f}s)"
    )


def training_programs(trainer, key: jax.Array, hp, state_shape=None) -> dict[str, tuple]:
    """What a run compiles: ``{name: (fn, example args, donate first arg)}`` for init, chunk, evaluate.

    ``state_shape`` (a TrainState or its shapes) saves tracing ``init`` where one is at hand.
    """
    state_shape = jax.eval_shape(trainer.init, key, hp) if state_shape is None else state_shape
    return {  # the longest compile first: _compile_all starts each as soon as it is lowered
        "chunk": (trainer.chunk, (state_shape, hp), True),
        "evaluate": (lambda params, k: trainer.evaluate(params, k, hp), (state_shape.learner.actor_params, key), False),
        "init": (trainer.init, (key, hp), False),
    }


def _compile_all(programs: dict[str, tuple]) -> tuple[dict[str, Any], float]:
    """AOT-compiles ``{name: (fn, args, donate)}``; returns ({name: compiled}, seconds).

    Tracing and lowering (Python, holding the GIL) run in turn, in the order given; each
    program's XLA compilation starts in a thread as soon as it is lowered, so the next one is
    traced while the first compiles (XLA releases the GIL, and a GPU host has cores to spare).
    """
    start = time.perf_counter()
    with ThreadPoolExecutor(len(programs)) as pool:
        futures = {
            name: pool.submit(jax.jit(fn, donate_argnums=(0,) if donate else ()).lower(*args).compile)
            for name, (fn, args, donate) in programs.items()
        }
        compiled = {name: future.result() for name, future in futures.items()}
    return compiled, time.perf_counter() - start


def _cached_or_compiled(config, trainer, key, hp, cache, echo) -> tuple[dict[str, Any], float]:
    """The three programs from ``cache`` if it has all of them, else compiled (and stored there)."""
    if cache is not None:
        start = time.perf_counter()
        loaded = {name: cache.load(config, name) for name in ("init", "chunk", "evaluate")}
        if all(program is not None for program in loaded.values()):
            echo(f"loaded the compiled programs from the executable cache {cache.directory}")
            return loaded, time.perf_counter() - start
    compiled, seconds = _compile_all(training_programs(trainer, key, hp))
    if cache is not None:
        try:
            for name, program in compiled.items():
                cache.store(config, name, program)
        except (OSError, TypeError, ValueError) as err:  # a full disk, or a backend that cannot serialise
            echo(f"executable cache not written: {err}")
    return compiled, seconds


def run_training(
    config: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    echo: Callable[[str], None] = print,
    max_chunks: int | None = None,
    devices: int | None = None,
    executable_cache: Any = None,
) -> dict[str, Any]:
    """Trains ``config`` into ``run_dir``; returns the summary also written to summary.json.

    ``resume`` continues from the latest checkpoint of ``run_dir``. ``max_chunks`` stops after
    that many chunks in this call (used by tests to simulate an interruption). ``devices``
    (default: all) spreads the envs over a device mesh and splits each replayed batch, so
    that the gradients are averaged across devices (see docs/multi_gpu.md); ``num_envs`` and
    ``batch_size`` are totals over the devices. ``executable_cache`` (an
    ``exec_cache.ExecutableCache``, one device only) loads the compiled programs from it when it
    has them and stores them when it has not.
    """
    runtime.set_triton_gemm(config.triton_gemm)  # before the backend starts, or a one-line error
    run_dir = Path(run_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    primary = jax.process_index() == 0  # with several hosts only process 0 writes logs and files
    if primary:
        write_config(run_dir, config)
    wall_start = time.perf_counter()
    trainer = make_train(config)
    hp = config.hyperparams()
    checkpoints = RunCheckpoints(run_dir)
    logger = None
    background = _Background()
    if primary:
        background.submit(_import_plotting)
    phases = {"setup_s": 0.0, "init_s": 0.0, "write_s": 0.0}  # the wall clock that is not compile, training or evaluation
    stop = {"requested": False}

    def on_sigint(signum, frame):
        if stop["requested"]:
            raise KeyboardInterrupt
        stop["requested"] = True
        echo("interrupt: finishing the current chunk, then checkpointing (Ctrl-C again to abort)")

    previous_handler = signal.signal(signal.SIGINT, on_sigint) if _main_thread() else None
    try:
        key = jax.random.PRNGKey(config.seed)
        mesh = sharding.make_mesh(devices)
        phases["setup_s"] = time.perf_counter() - wall_start
        multi = mesh.devices.size > 1
        if multi and executable_cache is not None:
            echo(f"executable cache: not used with {mesh.devices.size} devices (one device only)")
        if multi:
            shardings = sharding.state_shardings(
                jax.eval_shape(trainer.init, key, hp), mesh, config.num_envs, config.buffer_capacity
            )
            if config.batch_size % mesh.devices.size:
                raise ValueError(f"batch_size ({config.batch_size}) must be divisible by the number of devices ({mesh.devices.size})")
            trainer.td3.batch_sharding = sharding.batch_sharding(mesh)
            init, compile_s = sharding.compile_sharded_init(trainer, key, hp, shardings)
        else:
            compiled, compile_s = _cached_or_compiled(config, trainer, key, hp, executable_cache, echo)
            init, chunk_fn, eval_fn = compiled["init"], compiled["chunk"], compiled["evaluate"]
        with _timed(phases, "init_s"):
            state = jax.block_until_ready(init(key, hp))
        meta: dict[str, Any] = {"chunk": 0, "train_s": 0.0, "evals": [], "first_success": None}
        if resume and checkpoints.latest_step() is not None:
            state, meta = checkpoints.restore(state)
            if multi:
                state = sharding.shard_state(state, shardings)
            echo(f"resumed {run_dir} at chunk {meta['chunk']} ({int(state.env_steps):,} env steps)")
        elif resume:
            echo(f"no checkpoint in {run_dir}; starting fresh")
        if multi:
            chunk_fn, seconds = sharding.compile_sharded_chunk(trainer, state, hp, shardings)
            compile_s += seconds
            compiled, seconds = _compile_all({"evaluate": training_programs(trainer, key, hp, state)["evaluate"]})
            eval_fn = compiled["evaluate"]
            compile_s += seconds
        meta["compile_s"] = meta.get("compile_s", 0.0) + compile_s
        echo(
            f"{config.actor} actor, {config.num_envs} envs, {config.total_chunks} chunks of "
            f"{config.iters_per_chunk} iterations x {config.updates_per_iter} updates; "
            f"compiled in {compile_s:.1f}s on {mesh.devices.size} x {jax.devices()[0].device_kind}"
        )
        logger = _Logger(run_dir, append=resume, echo=echo, background=background) if primary else None
        eval_key = jax.random.PRNGKey(config.seed + EVAL_SEED_OFFSET)
        last_saved, last_saved_at = meta["chunk"], time.perf_counter()
        chunk = meta["chunk"]
        chunks_here = 0
        while chunk < config.total_chunks and not stop["requested"]:
            if max_chunks is not None and chunks_here >= max_chunks:
                break
            start = time.perf_counter()
            state, metrics = chunk_fn(state, hp)
            metrics: ChunkMetrics = jax.device_get(metrics)
            seconds = time.perf_counter() - start
            chunk += 1
            chunks_here += 1
            if not bool(metrics.finite):
                raise TrainingDiverged(
                    f"non-finite loss or parameter in chunk {chunk} (critic loss {float(metrics.critic_loss)}, "
                    f"actor loss {float(metrics.actor_loss)}); last good checkpoint: chunk {last_saved} in {run_dir}"
                )
            meta["train_s"] += seconds
            iters = config.iters_per_chunk
            row = {
                "chunk": chunk,
                "env_steps": int(metrics.env_steps),
                "wall_s": round(time.perf_counter() - wall_start, 3),
                "train_s": round(meta["train_s"], 3),
                "env_steps_per_s": iters * config.num_envs / seconds,
                "updates_per_s": iters * config.updates_per_iter / seconds,
                "critic_loss": float(metrics.critic_loss),
                "actor_loss": float(metrics.actor_loss),
                "q_mean": float(metrics.q_mean),
                "episodes": int(metrics.episodes),
                "episode_return": float(metrics.episode_return),
                "reached_rate": float(metrics.reached_rate),
                "held_rate": float(metrics.held_rate),
                "final_distance_mm": float(metrics.final_distance) * 1e3,
                "eval_reached_rate": "",
                "eval_held_rate": "",
                "eval_final_distance_mm": "",
            }
            if config.time_budget_s and meta["train_s"] >= config.time_budget_s:
                stop["requested"] = True
                echo(f"time budget of {config.time_budget_s:.0f}s of training reached: stopping")
            final = chunk >= config.total_chunks or stop["requested"]
            if (config.eval_every and chunk % config.eval_every == 0) or final:
                with _timed(meta, "eval_s"):
                    summary = eval_fn(state.learner.actor_params, jax.random.fold_in(eval_key, chunk)).summary()
                row.update(
                    eval_reached_rate=summary["reached_rate"],
                    eval_held_rate=summary["held_rate"],
                    eval_final_distance_mm=summary["final_distance_mm_median"],
                )
                record = {"chunk": chunk, "env_steps": row["env_steps"], "wall_s": row["wall_s"], "train_s": row["train_s"], **summary}
                meta["evals"].append(record)
                success, _ = _score(record)
                target = config.stop_success or 0.95  # what counts as a first success
                if config.stop_confirm and success >= target:
                    confirm_key = jax.random.fold_in(jax.random.fold_in(eval_key, chunk), CONFIRM_FOLD)
                    with _timed(meta, "eval_s"):
                        record["confirm"] = eval_fn(state.learner.actor_params, confirm_key).summary()
                    success = _confirmed_score(record)
                    echo(f"confirmation on fresh targets: reached {record['confirm']['reached_rate']:.3f}, "
                         f"held {record['confirm']['held_rate']:.3f}")
                if meta["first_success"] is None and success >= target:
                    meta["first_success"] = record
                if primary and _better(record, meta.get("best_eval")):
                    meta["best_eval"] = record
                    with _timed(phases, "write_s"):  # on this thread: orbax's saves must not overlap
                        _replace_policy(run_dir / BEST_POLICY, config, state.learner.actor_params, {"best_eval": record})
                if config.stop_success > 0 and success >= config.stop_success:
                    stop["requested"] = True
                    checked = " in both evaluations" if "confirm" in record else ""
                    echo(f"evaluation: reached and held both >= {config.stop_success}{checked} (lowest {success:.3f}): stopping")
            meta["chunk"] = chunk
            with _timed(phases, "write_s"):
                if logger is not None:
                    logger.row(row)
                    echo(_progress_line(config, chunk, row))
                by_chunks = config.checkpoint_every and chunk % config.checkpoint_every == 0
                by_time = config.checkpoint_every_s and time.perf_counter() - last_saved_at >= config.checkpoint_every_s
                if by_chunks or by_time or final:
                    checkpoints.save(chunk, state, jsonable(meta))
                    last_saved, last_saved_at = chunk, time.perf_counter()
        start = time.perf_counter()
        if chunk != last_saved:
            checkpoints.save(chunk, state, jsonable(meta))
        summary = {
            "run_dir": str(run_dir),
            "device": jax.devices()[0].device_kind,
            "chunks": chunk,
            "env_steps": int(state.env_steps),
            "compile_s": meta["compile_s"],
            "train_s": meta["train_s"],
            "eval_s": meta.get("eval_s", 0.0),
            "wall_s": time.perf_counter() - wall_start,
            **phases,
            "finished": chunk >= config.total_chunks or meta["first_success"] is not None,
            "last_eval": meta["evals"][-1] if meta["evals"] else None,
            "first_success": meta["first_success"],
            "best_eval": meta.get("best_eval"),
        }
        if primary:
            export_policy(run_dir / "policy", config, state.learner.actor_params, info={"trained": summary})
            if logger is not None:
                logger.close()
                logger = None
            background.close()  # TensorBoard's queued events are written before the summary says the run ended
            summary["write_s"] = phases["write_s"] + time.perf_counter() - start  # the plot below excepted
            summary["wall_s"] = time.perf_counter() - wall_start
            (run_dir / "summary.json").write_text(json.dumps(jsonable(summary), indent=2) + "\n")
            _plot_curve(run_dir)
        return summary
    finally:
        if logger is not None:
            logger.close()
        background.close(check=False)  # after an error: finish what was queued; the error in flight is the one raised
        checkpoints.close()
        if previous_handler is not None:
            signal.signal(signal.SIGINT, previous_handler)


def _score(record: dict[str, Any]) -> tuple[float, float]:
    """What "best" means for an evaluation: the lower of reached and held first, then held."""
    return min(record["reached_rate"], record["held_rate"]), record["held_rate"]


def _confirmed_score(record: dict[str, Any]) -> float:
    """The lower rate over an evaluation and its confirmation (``record["confirm"]``), if any."""
    confirm = record.get("confirm")
    return min(_score(record)[0], _score(confirm)[0]) if confirm else _score(record)[0]


def _better(record: dict[str, Any], best: dict[str, Any] | None) -> bool:
    return best is None or _score(record) > _score(best)


def _replace_policy(policy_dir: Path, config: TrainConfig, actor_params, info: dict[str, Any]) -> None:
    """Writes the policy beside ``policy_dir`` first, then swaps it in, so that a crash mid-write
    leaves the previous best (or its replacement) whole."""
    fresh = policy_dir.with_name(policy_dir.name + ".partial")
    stale = policy_dir.with_name(policy_dir.name + ".old")
    for leftover in (fresh, stale):
        shutil.rmtree(leftover, ignore_errors=True)
    export_policy(fresh, config, actor_params, info=info)
    if policy_dir.exists():
        policy_dir.rename(stale)
    fresh.rename(policy_dir)
    shutil.rmtree(stale, ignore_errors=True)


@contextlib.contextmanager
def _timed(totals: dict[str, float], key: str) -> Iterator[None]:
    """Adds the seconds the block takes to ``totals[key]`` (0 if absent)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        totals[key] = totals.get(key, 0.0) + time.perf_counter() - start


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _plot_curve(run_dir: Path) -> None:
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
    fig.savefig(run_dir / "learning_curve.png", dpi=110)


def _import_plotting() -> None:
    """Imports matplotlib's figure and Agg canvas (about 1 s) while the programs compile, so the
    learning curve at the end of the run costs only its drawing. A failed import is left for
    the plot itself to report."""
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError:
        pass
