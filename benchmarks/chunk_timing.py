"""Timing training chunks through the product's own run driver.

The speed benchmarks compile with ``snntd3_jax.training.programs.compile_programs`` (the init,
chunk and evaluation programs that ``train.py`` runs) and run the chunks with
``snntd3_jax.training.driver.run``; a ``ChunkTimer`` hook leaves the warm-up and a number of
untimed chunks behind, keeps the seconds of the next ``repeats`` chunks (the driver's own
figure: the host's wait for the chunk's results) and then stops the run.
"""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from snntd3_jax.config import TrainConfig
from snntd3_jax.training.driver import ChunkReport, Hook, Run, run
from snntd3_jax.training.programs import Programs


class ChunkTimer(Hook):
    """Seconds of ``repeats`` chunks after ``untimed`` ones; with ``after_steps``, only chunks that start
    with more than that many env steps done (the warm-up, random actions without updates, left behind)
    count, as untimed or timed."""

    def __init__(self, repeats: int, untimed: int = 1, after_steps: int | None = None):
        self.repeats, self.untimed, self.after_steps = repeats, untimed, after_steps
        self.times: list[float] = []
        self.metrics: Any = None  # the last chunk's metrics, on the host
        self._steps_before = 0  # env steps done when the next chunk starts (the init state has none)

    def after_chunk(self, run_: Run, report: ChunkReport) -> None:
        started_after = self._steps_before
        self._steps_before = int(np.ravel(report.metrics.env_steps)[0])  # members of a sweep step alike
        self.metrics = report.metrics
        if self.after_steps is not None and started_after <= self.after_steps:
            return  # a warm-up chunk
        if self.untimed > 0:
            self.untimed -= 1
            return
        self.times.append(report.seconds)
        if len(self.times) >= self.repeats:
            run_.request_stop(f"timed {self.repeats} chunks")

    @property
    def median_s(self) -> float:
        """The median of the timed chunks, s."""
        return statistics.median(self.times)

    @property
    def finite(self) -> bool:
        """No non-finite loss or parameter in the last chunk (of any member)."""
        return bool(np.all(self.metrics.finite))


def time_chunks(programs: Programs, state, config: TrainConfig, hp, timer: ChunkTimer) -> Run:
    """Runs ``programs``' chunks from ``state`` until ``timer`` has its chunks; returns the driver's finished run.

    The config's length and time budget are lifted (``TrainConfig.without_end``: host settings, the
    programs stay as compiled), so that only the timer ends the run.
    """
    return run(programs, state, [timer], config.without_end(), hp=hp)


__all__ = ["ChunkTimer", "time_chunks"]
