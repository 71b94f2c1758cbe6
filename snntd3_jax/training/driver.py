"""The run driver: compiled chunks, one after another, with hooks between them.

``run(programs, state, hooks, config)`` calls ``programs.chunk`` until the config's total
steps, its time budget of training seconds, or a hook's ``request_stop`` ends the run; after
each chunk every hook's ``after_chunk`` sees a ``ChunkReport`` (the chunk's metrics on the
host and its log row) in the order given, so that an evaluator's result is there for the
best-policy writer, the logger and the progress line after it. ``finish`` runs once at the
end, in the same order, also after an interrupt; nothing runs after an error but the hooks'
``close``. The host never touches the device loop: a chunk is one compiled call.

Ctrl-C (SIGINT) and SIGTERM finish the chunk in flight, let the hooks finish (checkpoint,
policy, summary) and return; a second Ctrl-C aborts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import signal
import threading
import time
from typing import Any, Callable, Iterator, Sequence

import jax
import numpy as np

from snntd3_jax.config import TrainConfig
from snntd3_jax.training.programs import Programs
from snntd3_jax.training.trainer import ChunkMetrics


@dataclasses.dataclass
class Run:
    """The host's view of a run in progress; hooks read it and add to ``meta``."""

    config: TrainConfig
    programs: Programs
    hp: Any
    state: Any  # the TrainState (stacked over members for a sweep), on the device
    meta: dict[str, Any]  # what a checkpoint keeps: chunk, train_s, evals, first_success, best_eval, ...
    phases: dict[str, float]  # wall-clock parts that are not compile, training or evaluation
    wall_start: float
    echo: Callable[[str], None] = print
    stop_reason: str | None = None
    hook_seconds: dict[str, float] = dataclasses.field(default_factory=dict)  # by hook class: see _call_hooks

    @property
    def chunk(self) -> int:
        return self.meta["chunk"]

    def request_stop(self, reason: str) -> None:
        """Ends the run after the hooks of this chunk (the first reason given is kept)."""
        self.stop_reason = self.stop_reason or reason

    def wall_s(self) -> float:
        return time.perf_counter() - self.wall_start

    def policy_params(self):
        """The actor that this run scores and writes (``RunConfig.eval_actor``), on the device."""
        return self.state.learner.actor(self.config.run.eval_actor)


@dataclasses.dataclass
class ChunkReport:
    """One chunk as the hooks see it."""

    chunk: int  # 1-based, counted over the whole run (resumed chunks included)
    metrics: ChunkMetrics  # on the host (numpy)
    seconds: float  # the chunk's device time, as the host waited for it
    final: bool  # the last chunk, known before the hooks run (total steps or time budget)
    row: dict[str, Any]  # the log row: the driver's figures, hooks add theirs (evaluations)
    evaluation: dict[str, Any] | None = None  # set by an evaluator hook


class Hook:
    """Something the driver does between chunks; each method may be left as it is."""

    def start(self, run: Run) -> None:
        """Before the first chunk (after init or resume)."""

    def after_chunk(self, run: Run, report: ChunkReport) -> None:
        """After each chunk, in the order of the hooks."""

    def finish(self, run: Run) -> None:
        """After the last chunk (or an interrupt), in the order of the hooks."""

    def close(self) -> None:
        """Always, last, also after an error: release files and threads."""


def run(programs: Programs, state, hooks: Sequence[Hook], config: TrainConfig, *, hp=None,
        meta: dict[str, Any] | None = None, echo: Callable[[str], None] = print, max_chunks: int | None = None,
        wall_start: float | None = None, phases: dict[str, float] | None = None) -> Run:
    """Runs chunks of ``programs`` from ``state`` until the run ends; returns the finished ``Run``.

    ``meta`` continues a resumed run (its chunk count and training seconds); ``max_chunks``
    stops after that many chunks in this call (tests use it to simulate an interruption).
    """
    meta = {"chunk": 0, "train_s": 0.0, "evals": [], "first_success": None, **(meta or {})}
    meta.setdefault("compile_s", 0.0)
    hp = config.hyperparams() if hp is None else hp
    run_ = Run(config, programs, hp, state, meta, phases if phases is not None else {},
               time.perf_counter() if wall_start is None else wall_start, echo)
    try:
        with _stop_on_signals(run_):
            _call_hooks(run_, hooks, "start")
            _check_budget(run_, "already spent")  # a resumed run whose budget is spent trains no more
            chunks_here = 0
            while run_.chunk < config.total_chunks and run_.stop_reason is None:
                if max_chunks is not None and chunks_here >= max_chunks:
                    break
                report = _one_chunk(run_)
                chunks_here += 1
                _call_hooks(run_, hooks, "after_chunk", report)
            _call_hooks(run_, hooks, "finish")
    finally:
        for hook in hooks:
            hook.close()
    return run_


def _call_hooks(run_: Run, hooks: Sequence[Hook], method: str, *args) -> None:
    """Calls ``method`` of each hook in turn, adding to ``run_.phases["hooks_s"]`` the seconds they
    take beyond what they clock themselves (evaluations in ``meta["eval_s"]``, files in
    ``phases["write_s"]``), and each hook's share to ``run_.hook_seconds`` by its class name."""
    def clocked() -> float:  # what the hooks clock themselves so far
        return run_.meta.get("eval_s", 0.0) + run_.phases.get("write_s", 0.0)

    for hook in hooks:
        start, before = time.perf_counter(), clocked()
        getattr(hook, method)(run_, *args)
        spent = time.perf_counter() - start - (clocked() - before)
        run_.phases["hooks_s"] = run_.phases.get("hooks_s", 0.0) + spent
        name = type(hook).__name__
        run_.hook_seconds[name] = run_.hook_seconds.get(name, 0.0) + spent


def _one_chunk(run_: Run) -> ChunkReport:
    config, start = run_.config, time.perf_counter()
    run_.state, metrics = run_.programs.chunk(run_.state, run_.hp)
    metrics = jax.device_get(metrics)
    seconds = time.perf_counter() - start
    run_.meta["chunk"] += 1
    run_.meta["train_s"] += seconds
    _check_budget(run_, "reached")
    final = run_.chunk >= config.total_chunks or run_.stop_reason is not None
    return ChunkReport(run_.chunk, metrics, seconds, final, _row(run_, metrics, seconds))


def _check_budget(run_: Run, how: str) -> None:
    """Asks the run to stop once its training seconds (resumed ones included) reach its time budget."""
    budget = run_.config.run.time_budget_s
    if budget and run_.meta["train_s"] >= budget:
        run_.request_stop(f"time budget of {budget:g}s of training {how}")


def _row(run_: Run, metrics: ChunkMetrics, seconds: float) -> dict[str, Any]:
    """The log row of a chunk (per member arrays for a sweep)."""
    config, iters = run_.config, run_.config.program.iters_per_chunk
    return {
        "chunk": run_.chunk,
        "env_steps": metrics.env_steps,
        "wall_s": round(run_.wall_s(), 3),
        "train_s": round(run_.meta["train_s"], 3),
        "env_steps_per_s": iters * config.env.num_envs / seconds,
        "updates_per_s": iters * config.td3.updates_per_iter / seconds,
        "critic_loss": metrics.critic_loss,
        "actor_loss": metrics.actor_loss,
        "q_mean": metrics.q_mean,
        "episodes": metrics.episodes,
        "episode_return": metrics.episode_return,
        "reached_rate": metrics.reached_rate,
        "held_rate": metrics.held_rate,
        "final_distance_mm": np.asarray(metrics.final_distance, np.float64) * 1e3,  # in float64, as the log always had it
    }


@contextlib.contextmanager
def _stop_on_signals(run_: Run) -> Iterator[None]:
    """SIGINT and SIGTERM request a stop after the chunk in flight; a second SIGINT aborts."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be set on the main thread
        return

    def on_signal(signum, frame):
        if run_.stop_reason is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        run_.request_stop("interrupted")
        name = "Ctrl-C" if signum == signal.SIGINT else "SIGTERM"
        run_.echo(f"{name}: finishing the current chunk, then checkpointing (Ctrl-C again to abort)")

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextlib.contextmanager
def timed(totals: dict[str, float], key: str) -> Iterator[None]:
    """Adds the seconds the block takes to ``totals[key]`` (0 if absent)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        totals[key] = totals.get(key, 0.0) + time.perf_counter() - start


__all__ = ["ChunkReport", "Hook", "Run", "run", "timed"]
