"""A chunk run by the host as two small programs per iteration (``ProgramConfig.chunk_loop`` "host").

The default chunk is one program: a ``lax.scan`` over ``iters_per_chunk`` iterations, each an
env step in every env and the gradient updates. XLA compiles that program on one thread, and
on a GPU the env step and the updates are each about half of its compile
(``benchmarks/compile_parts.py``, docs/learner.md). Here the same iteration is cut in two,
``collect`` (the env step, the actor's action, the buffer's write) and ``learn`` (the updates),
each compiled on its own thread at the same time (on one GPU the default, ``chunk_loop`` "auto"), and the host calls them in turn
``iters_per_chunk`` times; ``pack`` before and ``finish`` after (the state back, the chunk's
``ChunkMetrics``) run once per chunk. The calls are dispatched asynchronously, each donating
its state to the next, so the host waits only once per chunk, for the metrics, as with the
scanned chunk.

A call costs the host time per array it is given: given the defaults' state as its 203 arrays,
the pieces ran a chunk 43% slower than the scan on an H100 (benchmarks/pages/compile.md). So
they do not take the state as its pytree: ``Packing`` holds its small leaves as one flat array
per dtype and passes only the large ones (the replay buffer's columns) as they are, a dozen
arrays in all, and the pieces unpack and pack inside the compiled program, where slicing and
concatenating a few MB costs microseconds; packed, the chunk runs as fast as the scan.

The computation is the scanned chunk's, in the same order: the same keys, the same updates
(to the rounding of XLA fusing each program on its own), the same metrics.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

PIECES = ("pack", "collect", "learn", "finish")  # in the order they are compiled
LARGE = 1 << 18  # elements from which a leaf is passed as it is, not packed


@dataclasses.dataclass(frozen=True)
class Packing:
    """How a pytree of arrays is held as few: its small leaves as one flat array per dtype (in
    leaf order), its large ones (``LARGE`` elements or more) as they are."""

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[Any, ...]
    groups: tuple[tuple[int, ...], ...]  # leaf indices of each packed array
    large: tuple[int, ...]  # leaf indices passed as they are

    @classmethod
    def of(cls, tree) -> "Packing":
        """The packing of ``tree`` (arrays or shapes, e.g. from ``jax.eval_shape``)."""
        leaves, treedef = jax.tree.flatten(tree)
        groups: dict[str, list[int]] = {}
        large = []
        for i, leaf in enumerate(leaves):
            if math.prod(leaf.shape) >= LARGE or jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key):
                large.append(i)
            else:
                groups.setdefault(np.dtype(leaf.dtype).str, []).append(i)
        return cls(treedef, tuple(tuple(leaf.shape) for leaf in leaves), tuple(leaf.dtype for leaf in leaves),
                   tuple(tuple(g) for g in groups.values()), tuple(large))

    def packed_shapes(self) -> tuple[jax.ShapeDtypeStruct, ...]:
        """The shapes of ``pack``'s arrays."""
        return tuple(jax.ShapeDtypeStruct((sum(math.prod(self.shapes[i]) for i in group),), self.dtypes[group[0]])
                     for group in self.groups)

    def split(self, tree) -> tuple[list, list]:
        """(small leaves, large leaves) of ``tree``, on the host side: no device work."""
        leaves = self.treedef.flatten_up_to(tree)
        return [leaves[i] for group in self.groups for i in group], [leaves[i] for i in self.large]

    def join(self, small: list, large: list):
        """The tree from ``split``'s two lists."""
        leaves: list = [None] * len(self.shapes)
        order = [i for group in self.groups for i in group]
        for i, leaf in zip(order, small):
            leaves[i] = leaf
        for i, leaf in zip(self.large, large):
            leaves[i] = leaf
        return self.treedef.unflatten(leaves)

    def pack(self, small: list) -> tuple[jax.Array, ...]:
        """``split``'s small leaves as one flat array per group (traced: inside a program)."""
        it = iter(small)
        return tuple(jnp.concatenate([jnp.ravel(next(it)) for _ in group]) for group in self.groups)

    def unpack(self, packed: tuple[jax.Array, ...]) -> list:
        """``pack``'s arrays back to the small leaves, in ``split``'s order (traced)."""
        small = []
        for group, flat in zip(self.groups, packed):
            offset = 0
            for i in group:
                size = math.prod(self.shapes[i])
                small.append(flat[offset:offset + size].reshape(self.shapes[i]))
                offset += size
        return small

    def packed(self, tree) -> tuple[tuple[jax.Array, ...], list]:
        """(packed small leaves, large leaves) of ``tree`` (traced)."""
        small, large = self.split(tree)
        return self.pack(small), large

    def unpacked(self, packed: tuple[jax.Array, ...], large: list):
        """The tree from ``packed``'s two parts (traced)."""
        return self.join(self.unpack(packed), large)


@dataclasses.dataclass(frozen=True)
class Layout:
    """The packings of a host-loop chunk's arguments: the state, the hyperparameters and the
    running sums ((update totals, episode sums), held as one float32 array)."""

    state: Packing
    hp: Packing
    sums: Packing

    @classmethod
    def of(cls, trainer, state, hp) -> "Layout":
        return cls(Packing.of(state), Packing.of(hp), Packing.of(jax.eval_shape(trainer.zero_sums)))

    def zeros(self) -> tuple[np.ndarray, ...]:
        """The running sums at the start of a chunk, packed, on the host."""
        return tuple(np.zeros(shape.shape, shape.dtype) for shape in self.sums.packed_shapes())


def pieces(trainer, layout: Layout) -> dict[str, tuple[Callable, tuple[int, ...]]]:
    """``{name: (function, donated argument positions)}`` of a host-loop chunk's programs.

    ``pack(small, hp) -> (packed state, packed hp)`` (``small``: the state's small leaves, as
    ``Packing.split`` gives them); ``collect`` and ``learn``
    ``(packed state, large, sums, packed hp) -> (packed state, large, sums)``;
    ``finish(packed state, large, sums) -> (small, ChunkMetrics)``.
    """
    s, h, acc = layout.state, layout.hp, layout.sums

    def pack(small, hp):
        return s.pack(small), h.packed(hp)[0]

    def step(half):
        def piece(packed, large, sums, hp):
            state, (totals, episode) = s.unpacked(packed, large), acc.unpacked(sums, [])
            hp = h.unpacked(hp, [])
            if half == "collect":
                state, episode = trainer.collect_into(state, episode, hp)
            else:
                state, totals = trainer.learn_into(state, totals, hp)
            packed, large = s.packed(state)
            return packed, large, acc.packed((totals, episode))[0]
        piece.__name__ = half  # the program's name in JAX's compile events (benchmarks/compile_time.py)
        return piece

    def finish(packed, large, sums):
        state, (totals, episode) = s.unpacked(packed, large), acc.unpacked(sums, [])
        return s.split(state)[0], trainer.chunk_metrics(state, totals, episode)

    return {"pack": (pack, ()), "collect": (step("collect"), (0, 1, 2)), "learn": (step("learn"), (0, 1, 2)),
            "finish": (finish, ())}


def example_args(trainer, layout: Layout, state, hp) -> dict[str, tuple]:
    """Arguments (shapes) for tracing each of ``pieces(trainer, layout)``."""
    small, large = layout.state.split(state)
    packed, hp_packed, sums = layout.state.packed_shapes(), layout.hp.packed_shapes(), layout.sums.packed_shapes()
    return {"pack": (small, hp), "collect": (packed, large, sums, hp_packed), "learn": (packed, large, sums, hp_packed),
            "finish": (packed, large, sums)}


@dataclasses.dataclass
class HostLoopChunk:
    """``chunk(state, hp) -> (state, ChunkMetrics)`` from the compiled pieces, called like the scanned chunk."""

    pack: Callable[..., Any]
    collect: Callable[..., Any]
    learn: Callable[..., Any]
    finish: Callable[..., Any]
    iters: int
    trainer: Any
    layout: Layout | None = None  # from the first state (the same as the pieces were compiled for)

    def __call__(self, state, hp):
        if self.layout is None:
            self.layout = Layout.of(self.trainer, state, hp)
        small, large = self.layout.state.split(state)
        packed, hp_packed = self.pack(small, hp)
        sums = jax.device_put(self.layout.zeros())  # fresh buffers: the pieces donate them
        for _ in range(self.iters):
            packed, large, sums = self.collect(packed, large, sums, hp_packed)
            packed, large, sums = self.learn(packed, large, sums, hp_packed)
        small, metrics = self.finish(packed, large, sums)
        return self.layout.state.join(small, large), metrics


__all__ = ["LARGE", "PIECES", "HostLoopChunk", "Layout", "Packing", "example_args", "pieces"]
