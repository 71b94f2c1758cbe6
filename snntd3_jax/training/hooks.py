"""What a training run does between chunks: the driver's hooks (``snntd3_jax.training.driver``).

* ``DivergenceCheck``: a non-finite loss or parameter stops the run before anything of that
  chunk is written, so the last checkpoint stays the last good one;
* ``Evaluator``: every ``eval_every`` chunks (in a run with a stop rule, once the training
  episodes have held ``eval_gate``) and after the last, the deterministic policy on fresh
  targets; the stop rule (``stop_success``, with ``stop_confirm`` a second evaluation on
  as many fresh targets) and the first success;
* ``BestPolicy``: ``policy_best/``, the actor of the evaluation that beat the earlier ones (the
  lower of its reached and held rates, then held), kept on the host and written on the
  checkpoints' schedule and at the end;
* ``CsvLog``: ``log.csv``, and TensorBoard events on a background thread where installed;
* ``Progress``: the printed line per chunk;
* ``Checkpointer``: every ``checkpoint_every`` chunks or ``checkpoint_every_s`` seconds, and at
  the end.

Evaluations draw fresh targets each time, so a fresh-seed ``evaluate.py`` is the honest
figure for a run's policy.
"""

from __future__ import annotations

import csv
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from snntd3_jax.config import RunConfig, TrainConfig
from snntd3_jax.checkpoints import RunCheckpoints
from snntd3_jax.files import WriteFailed, first_line, jsonable, write_text_atomic
from snntd3_jax.policy.files import export_policy
from snntd3_jax.training.driver import ChunkReport, Hook, Run, timed
from snntd3_jax.training.tfevents import EventWriter

EVAL_SEED_OFFSET = 1_000_003  # evaluation keys never coincide with a training seed's
CONFIRM_FOLD = 1  # a confirming evaluation's key: the evaluation's own, folded with this
FIRST_SUCCESS = 0.95  # what counts as a run's first success when it has no stop_success

LOG_FIELDS = (
    "chunk", "env_steps", "wall_s", "train_s", "env_steps_per_s", "updates_per_s", "critic_loss", "actor_loss",
    "q_mean", "episodes", "episode_return", "reached_rate", "held_rate", "final_distance_mm",
    "eval_reached_rate", "eval_held_rate", "eval_final_distance_mm",
)


class TrainingDiverged(RuntimeError):
    """A non-finite loss or parameter; the message says where and which checkpoint survives."""


class DivergenceCheck(Hook):
    """Raises ``TrainingDiverged`` after a chunk with a non-finite loss or parameter."""

    def __init__(self, run_dir: Path):
        self.run_dir = run_dir

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        metrics = report.metrics
        if not bool(metrics.finite):
            raise TrainingDiverged(
                f"non-finite loss or parameter in chunk {report.chunk} (critic loss {float(metrics.critic_loss)}, "
                f"actor loss {float(metrics.actor_loss)}); last good checkpoint: chunk "
                f"{run.meta.get('saved_chunk', 0)} in {self.run_dir}"
            )


def score(record: dict[str, Any]) -> tuple[float, float]:
    """What "best" means for an evaluation: the lower of reached and held first, then held."""
    return min(record["reached_rate"], record["held_rate"]), record["held_rate"]


def confirmed_score(record: dict[str, Any]) -> float:
    """The lower rate over an evaluation and its confirmation (``record["confirm"]``), if any."""
    confirm = record.get("confirm")
    return min(score(record)[0], score(confirm)[0]) if confirm else score(record)[0]


def eval_key(config: TrainConfig) -> jax.Array:
    """The key whose folds (by chunk) give a run's evaluation targets."""
    return jax.random.PRNGKey(config.run.seed + EVAL_SEED_OFFSET)


class Evaluator(Hook):
    """Evaluates on schedule, applies the stop rule and records ``meta["evals"]`` and the first success."""

    def start(self, run: Run) -> None:
        self.key = eval_key(run.config)
        cfg = run.config.run
        self.gated = cfg.stop_success > 0 and cfg.eval_gate > 0  # until the training episodes hold eval_gate
        # JAX compiles an eager op the first time it runs (0.3-0.7 s for fold_in on a CPU): done
        # here on a thread of its own, beside the first chunks, not in the loop's first evaluation
        self.warm = threading.Thread(target=lambda: jax.block_until_ready(jax.random.fold_in(self.key, 0)),
                                     name="snntd3-eval-keys", daemon=True)
        self.warm.start()

    def _evaluate(self, run: Run, key: jax.Array) -> dict[str, Any]:
        with timed(run.meta, "eval_s"):
            return run.programs.evaluate(run.policy_params(), key, run.hp).summary()

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        cfg = run.config.run
        if self.gated and report.row["episodes"] and float(report.row["held_rate"]) >= cfg.eval_gate:
            self.gated = False
            run.echo(f"the training episodes held {float(report.row['held_rate']):.3f} >= {cfg.eval_gate:g}: "
                     "evaluating from here on")
        scheduled = cfg.eval_every and report.chunk % cfg.eval_every == 0 and not self.gated
        if not (scheduled or report.final):
            return
        self.warm.join()
        key = jax.random.fold_in(self.key, report.chunk)
        summary = self._evaluate(run, key)
        report.row.update(eval_reached_rate=summary["reached_rate"], eval_held_rate=summary["held_rate"],
                          eval_final_distance_mm=summary["final_distance_mm_median"])
        row = report.row
        record = {"chunk": report.chunk, "env_steps": int(row["env_steps"]), "wall_s": row["wall_s"],
                  "train_s": row["train_s"], **summary}
        run.meta["evals"].append(record)
        report.evaluation = record
        success, target = score(record)[0], cfg.stop_success or FIRST_SUCCESS
        if cfg.stop_confirm and success >= target:
            record["confirm"] = self._evaluate(run, jax.random.fold_in(key, CONFIRM_FOLD))
            success = confirmed_score(record)
            run.echo(f"confirmation on fresh targets: reached {record['confirm']['reached_rate']:.3f}, "
                     f"held {record['confirm']['held_rate']:.3f}")
        if run.meta["first_success"] is None and success >= target:
            run.meta["first_success"] = record
        if cfg.stop_success > 0 and success >= cfg.stop_success:
            checked = " in both evaluations" if "confirm" in record else ""
            run.request_stop(f"evaluation: reached and held both >= {cfg.stop_success}{checked} (lowest {success:.3f})")


def write_policy(policy_dir: Path, config: TrainConfig, actor_params, info: dict[str, Any]) -> None:
    """``export_policy`` (which swaps the new policy in whole), with a failure as one ``WriteFailed`` line."""
    try:
        export_policy(policy_dir, config, actor_params, info=info)
    except Exception as err:  # orbax and the file system raise many types
        raise WriteFailed(f"cannot write the policy {policy_dir}: {first_line(err)}; the previous one is kept") from None


def checkpoint_due(cfg: RunConfig, chunk: int, last_s: float) -> bool:
    """Whether the checkpoints' schedule (``RunConfig.checkpoint_every`` chunks or
    ``checkpoint_every_s`` seconds since ``last_s``, a ``perf_counter`` time) falls after ``chunk``."""
    by_chunks = cfg.checkpoint_every and chunk % cfg.checkpoint_every == 0
    by_time = cfg.checkpoint_every_s and time.perf_counter() - last_s >= cfg.checkpoint_every_s
    return bool(by_chunks or by_time)


class BestPolicy(Hook):
    """Keeps the actor of the best evaluation so far in ``policy_dir``.

    When an evaluation beats the earlier ones its actor is copied to the host (the chunk that
    follows donates the state; a transfer of a few hundred kB, where a copy on the device would
    compile an op per parameter shape the first time) and written later: on the checkpoints' schedule
    (``checkpoint_every`` chunks, ``checkpoint_every_s`` seconds) and at the end, also the end of
    a run stopped by an error. So the writes leave the loop of a short run, and a crash loses
    no more of policy_best/ than of the checkpoints. ``run.meta["best_eval"]`` is the evaluation
    of the policy on disk.
    """

    def __init__(self, policy_dir: Path):
        self.policy_dir = policy_dir
        self.pending: tuple[dict[str, Any], Any] | None = None  # (evaluation, actor) not yet written
        self.run: Run | None = None

    def start(self, run: Run) -> None:
        self.run, self.written_at = run, time.perf_counter()

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        record = report.evaluation
        best = self.pending[0] if self.pending is not None else run.meta.get("best_eval")
        if record is not None and (best is None or score(record) > score(best)):
            self.pending = (record, jax.tree.map(np.array, jax.device_get(run.policy_params())))  # one transfer; copies, never views
        if self.pending is not None and checkpoint_due(run.config.run, report.chunk, self.written_at):
            self.write(run)

    def write(self, run: Run) -> None:
        """Writes the pending best actor, if any."""
        if self.pending is None:
            return
        record, actor_params = self.pending
        with timed(run.phases, "write_s"):  # on this thread: orbax's saves must not overlap
            write_policy(self.policy_dir, run.config, actor_params, {"best_eval": record})
        run.meta["best_eval"], self.pending, self.written_at = record, None, time.perf_counter()

    def finish(self, run: Run) -> None:
        self.write(run)

    def close(self) -> None:
        if self.pending is not None and self.run is not None:  # the run stopped on an error: keep its best
            try:
                self.write(self.run)
            except WriteFailed as err:
                self.run.echo(f"policy_best not written: {err}")


class Background:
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


class CsvLog(Hook):
    """``log.csv`` (appended to on resume) and TensorBoard events, opened and written on the
    background thread; ``writer(folder)`` makes the events writer (``tfevents.EventWriter``, which
    needs neither torch nor TensorBoard; tests pass slow ones)."""

    def __init__(self, run_dir: Path, append: bool, background: Background,
                 writer: Callable[[Path], Any] = EventWriter):
        self.path = run_dir / "log.csv"
        self.tensorboard_dir = run_dir / "tensorboard"
        self.append, self.background, self.writer = append, background, writer
        self.file = None

    def start(self, run: Run) -> None:
        new = not (self.append and self.path.is_file())
        if not new:
            keep_rows_up_to(self.path, run.chunk)
        self.file = open(self.path, "w" if new else "a", newline="")
        self.csv = csv.DictWriter(self.file, fieldnames=LOG_FIELDS, extrasaction="ignore", restval="")
        if new:
            self.csv.writeheader()
        self.tensorboard = self.background.submit(self.writer, self.tensorboard_dir)

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        with timed(run.phases, "write_s"):
            row = _plain(report.row)
            self.csv.writerow(row)
            self.file.flush()
            scalars = {k: float(v) for k, v in row.items() if k not in ("chunk", "env_steps") and v not in ("", None)}
            self.background.submit(self._tensorboard_row, scalars, int(row["env_steps"]))

    def _tensorboard_row(self, scalars: dict[str, float], step: int) -> None:
        writer = self.tensorboard.result()
        for key, value in scalars.items():
            writer.add_scalar(key, value, step)
        writer.flush()  # a row at a time, so that TensorBoard follows the run

    def finish(self, run: Run) -> None:
        self.close()  # before the run's files are finished, which waits for the background writes

    def _close_tensorboard(self) -> None:
        self.tensorboard.result().close()

    def close(self) -> None:
        """Closes the CSV now and TensorBoard after the writes queued before it."""
        if self.file is not None:
            self.file.close()
            self.file = None
            self.background.submit(self._close_tensorboard)


def keep_rows_up_to(path: Path, chunk: int) -> None:
    """Drops the rows of ``log.csv`` after ``chunk`` (those of chunks a resumed run does again) and a
    last row cut short by a write that did not finish; rewrites the file only if it drops any."""
    with open(path, newline="") as f:
        lines = f.read().splitlines(keepends=True)
    if not lines:
        return
    kept = [lines[0]]
    for line in lines[1:]:
        row = next(csv.reader([line]), [])
        whole = line.endswith("\n") and len(row) == len(LOG_FIELDS)
        if whole and row[0].isdigit() and int(row[0]) <= chunk:
            kept.append(line)
    if len(kept) < len(lines):
        write_text_atomic(path, "".join(kept))


def _plain(row: dict[str, Any]) -> dict[str, Any]:
    """A log row with numpy scalars as Python numbers (ints for the counts)."""
    out = {}
    for key, value in row.items():
        if key in ("chunk", "env_steps", "episodes"):
            out[key] = int(value)
        elif value == "" or value is None:
            out[key] = ""
        else:
            out[key] = float(value) if key not in ("wall_s", "train_s") else value
    return out


class Progress(Hook):
    """The printed line per chunk: steps, speed, training episodes and the evaluation; what its
    figures mean and where the run's files go, once at the start."""

    def __init__(self, run_dir: Path | None = None):
        self.run_dir = run_dir

    def start(self, run: Run) -> None:
        env, cfg = run.config.env, run.config.run
        mm = env.success_radius * 1e3
        every = f"every {cfg.eval_every} chunks and at the end" if cfg.eval_every else "at the end"
        if cfg.eval_every and cfg.stop_success > 0 and cfg.eval_gate > 0:
            every = f"every {cfg.eval_every} chunks once the training episodes hold {cfg.eval_gate:g}, and at the end"
        run.echo(f"each line: env steps so far, speed, then the training episodes that ended in the chunk: their mean "
                 f"return, 'reached' (the share whose fingertip came within {mm:g} mm of the target) and 'held' "
                 f"(within {mm:g} mm over the last 50 steps); 'eval' is the policy without noise on "
                 f"{run.config.program.eval_episodes} fresh targets, {every}.")
        if self.run_dir is not None:
            run.echo(f"the run writes {self.run_dir}: log.csv, checkpoints/, policy_best/ (the best evaluation), and at "
                     "the end policy/ (for evaluate.py), summary.json and learning_curve.png")

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        with timed(run.phases, "write_s"):
            run.echo(progress_line(run.config, report.chunk, _plain(report.row)))

    def finish(self, run: Run) -> None:
        if run.stop_reason and run.stop_reason != "interrupted":
            run.echo(f"{run.stop_reason}: stopping")


def progress_line(config: TrainConfig, chunk: int, row: dict[str, Any]) -> str:
    eval_part = ""
    if row.get("eval_reached_rate", "") != "":
        eval_part = f" | eval reached {row['eval_reached_rate']:.3f} held {row['eval_held_rate']:.3f}"
    if row["episodes"]:
        train_part = f"return {row['episode_return']:8.1f} reached {row['reached_rate']:.3f} held {row['held_rate']:.3f}"
    else:
        train_part = "no episode ended in this chunk".ljust(46)
    budget = config.run.time_budget_s
    clock = f"{row['wall_s']:.0f}s; training {row['train_s']:.0f}s of {budget:g}s" if budget else f"{row['wall_s']:.0f}s"
    chunks = f"{chunk:>4}" if budget else f"{chunk:>4}/{config.total_chunks}"  # a budget, not the steps, ends it
    return (
        f"[{chunks}] {row['env_steps']:>12,} steps "
        f"{row['env_steps_per_s'] / 1e3:7.1f}k steps/s {row['updates_per_s']:7.0f} upd/s "
        f"{train_part}{eval_part} ({clock})"
    )


class Checkpointer(Hook):
    """Checkpoints by chunks or by wall clock, and the last chunk at the end. ``saved_chunk`` is the
    chunk of the last checkpoint written whole (the one a resumed run would start from).

    ``defer_last``: the last checkpoint is only started (orbax writes it on its threads) and
    ``complete`` waits for it, so that whoever calls it overlaps its own writes (the final policy,
    the learning curve) with the checkpoint's instead of queueing behind them."""

    def __init__(self, checkpoints: RunCheckpoints, defer_last: bool = False):
        self.checkpoints, self.defer_last = checkpoints, defer_last
        self.saved_chunk: int | None = None

    def start(self, run: Run) -> None:
        run.meta["saved_chunk"] = run.chunk
        self.saved_chunk = run.chunk if run.chunk else None  # a fresh run has no checkpoint yet
        self.saved_at = time.perf_counter()

    def _save(self, run: Run, last: bool = False) -> None:
        wait = not (last and self.defer_last)
        self.checkpoints.save(run.chunk, run.state, jsonable(run.meta), run.config, wait=wait)
        run.meta["saved_chunk"], self.saved_at = run.chunk, time.perf_counter()
        if wait:
            self.saved_chunk = run.chunk

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        if checkpoint_due(run.config.run, report.chunk, self.saved_at) or report.final:
            with timed(run.phases, "write_s"):
                self._save(run, last=report.final)

    def finish(self, run: Run) -> None:
        if run.chunk != run.meta["saved_chunk"]:  # a run stopped by a hook: its last chunk was not known as final
            with timed(run.phases, "write_s"):
                self._save(run, last=True)

    def complete(self) -> None:
        """Waits for a deferred last checkpoint and writes its checksums (WriteFailed if it failed)."""
        step = self.checkpoints.finish_save()
        if step is not None:
            self.saved_chunk = step


__all__ = [
    "Background", "BestPolicy", "Checkpointer", "CsvLog", "DivergenceCheck", "Evaluator", "Progress",
    "TrainingDiverged", "confirmed_score", "eval_key", "progress_line", "score", "write_policy",
]
