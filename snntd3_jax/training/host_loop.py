"""A chunk run by the host as two small programs per iteration (``ProgramConfig.chunk_loop`` "host").

The default chunk is one program: a ``lax.scan`` over ``iters_per_chunk`` iterations, each an
env step in every env and the gradient updates. XLA compiles that program on one thread, and
on a GPU the env step and the updates are each about half of its compile
(``benchmarks/compile_parts.py``, docs/learner.md). Here the same iteration is cut in two,
``collect`` (the env step, the actor's action, the buffer's write) and ``learn`` (the updates),
each compiled on its own thread at the same time, and the host calls them in turn
``iters_per_chunk`` times, then ``finish`` turns the running sums into the chunk's
``ChunkMetrics``. The calls are dispatched asynchronously, each donating the state to the
next, so the host waits only once per chunk, for the metrics, as with the scanned chunk.

The computation is the scanned chunk's, in the same order: the same keys, the same updates
(to the rounding of XLA fusing each program on its own), the same metrics.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import numpy as np


PIECES = ("collect", "learn", "finish")  # in the order they are compiled and called


def pieces(trainer) -> dict[str, tuple[Callable, tuple[int, ...]]]:
    """``{name: (function, donated argument positions)}`` of the three programs of a host-loop chunk."""
    return {
        "collect": (trainer.collect_into, (0, 1)),
        "learn": (trainer.learn_into, (0, 1)),
        "finish": (trainer.chunk_metrics, ()),
    }


def example_args(trainer, state, hp) -> dict[str, tuple]:
    """Arguments (shapes suffice) for tracing each piece of ``pieces(trainer)``."""
    totals, sums = jax.eval_shape(trainer.zero_sums)  # shapes: nothing runs or compiles here
    return {"collect": (state, sums, hp), "learn": (state, totals, hp), "finish": (state, totals, sums)}


@dataclasses.dataclass
class HostLoopChunk:
    """``chunk(state, hp) -> (state, ChunkMetrics)`` from the compiled pieces, called like the scanned chunk."""

    collect: Callable[..., Any]
    learn: Callable[..., Any]
    finish: Callable[..., Any]
    iters: int
    zeros: tuple  # (update totals, episode sums) of zeros on the host, put on the device per chunk

    def __call__(self, state, hp):
        totals, sums = jax.device_put(self.zeros)  # fresh buffers: the pieces donate them
        for _ in range(self.iters):
            state, sums = self.collect(state, sums, hp)
            state, totals = self.learn(state, totals, hp)
        return state, self.finish(state, totals, sums)


def host_zeros(trainer) -> tuple:
    """``trainer.zero_sums()`` as numpy arrays, for ``HostLoopChunk.zeros`` (made on the host, so that
    assembling the chunk compiles nothing)."""
    return jax.tree.map(lambda leaf: np.zeros(leaf.shape, leaf.dtype), jax.eval_shape(trainer.zero_sums))


__all__ = ["PIECES", "HostLoopChunk", "example_args", "host_zeros", "pieces"]
