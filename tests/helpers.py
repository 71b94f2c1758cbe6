"""What the tests share: the repository's paths and a CPU-sized training config."""

from pathlib import Path
from typing import Any

from flax import struct

ROOT = Path(__file__).resolve().parents[1]  # the repository
DATA = ROOT / "tests" / "data"


def tiny_config(**overrides):
    """A TrainConfig small enough to compile and run in seconds on a CPU: the design's recipe (the
    defaults before 2026-12, as the CLI tests' ``--preset design``) at that size."""
    from snntd3_jax.config import PRESETS, TrainConfig

    values = dict(
        PRESETS["design"],
        num_envs=4, hidden=16, timesteps=2, batch_size=16, updates_per_iter=2, buffer_size=256,
        warmup_steps=16, iters_per_chunk=4, total_steps=16 + 4 * 4 * 3, eval_every=2, eval_episodes=4,
        checkpoint_every=1, episode_length=20,
    )
    values.update(overrides)
    return TrainConfig.of(**values)


@struct.dataclass
class SmallLearner:
    actor_params: Any

    def actor(self, which: str = "online") -> Any:  # LearnerState.actor; the stand-in has one actor
        return self.actor_params


@struct.dataclass
class SmallState:
    """A stand-in for a TrainState as RunCheckpoints saves it, with nothing to compile."""

    learner: SmallLearner
    buffer: Any


def small_state(config, fill: float) -> SmallState:
    """The actor's parameters for ``config`` and a buffer-like array, every value distinct and set by
    ``fill``, so that two fills never give equal states."""
    import jax
    import numpy as np

    from snntd3_jax.policy.loader import template_params

    def filled(x):
        return (fill + np.arange(x.size, dtype=np.float32).reshape(x.shape) * 1e-3).astype(x.dtype)

    params = jax.tree.map(filled, template_params(config))
    return SmallState(learner=SmallLearner(actor_params=params), buffer=filled(np.zeros((64, 5), np.float32)))


def same_tree(a, b) -> bool:
    """Whether two pytrees have the same leaves, by key path, bit for bit."""
    import jax
    import numpy as np

    def by_path(tree):
        return {jax.tree_util.keystr(k): np.asarray(v) for k, v in jax.tree_util.tree_flatten_with_path(tree)[0]}

    a, b = by_path(a), by_path(b)
    return a.keys() == b.keys() and all(a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]) for k in a)


class DiskFull:
    """Within ``with DiskFull(n):`` the ``n``-th file opened for writing (counting only paths that
    contain ``only``) fails its first write with ENOSPC, as a disk that fills up would.

    Python's own writes alone: orbax's array data goes through tensorstore, which this cannot
    reach. ``hit`` says whether the failure happened (False: fewer than ``n`` files were written).
    """

    def __init__(self, n: int, only: str = ""):
        self.n, self.only, self.count, self.hit = n, only, 0, False

    def __enter__(self):
        import builtins
        import errno
        import os
        import threading

        self._builtins, self._real_open, lock = builtins, builtins.open, threading.Lock()
        real_open = self._real_open

        class FullFile:
            def __init__(self, f):
                self._f = f

            def write(self, data):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self._f.name))

            def __getattr__(self, name):
                return getattr(self._f, name)

            def __enter__(self):
                return self

            def __exit__(self, *exc):
                self._f.close()

        def full_open(file, mode="r", *args, **kwargs):
            f = real_open(file, mode, *args, **kwargs)
            if any(c in mode for c in "wax+") and self.only in str(file):
                with lock:
                    self.count += 1
                    fail = self.count == self.n
                if fail:
                    self.hit = True
                    return FullFile(f)
            return f

        builtins.open = full_open
        return self

    def __exit__(self, *exc):
        self._builtins.open = self._real_open


def fake_programs(seconds_per_chunk, env_steps_per_chunk=100):
    """Programs whose chunk sleeps its given seconds and counts env steps: the run driver's view, no compile."""
    import time
    import types

    import numpy as np

    from snntd3_jax.training.trainer import ChunkMetrics

    calls = []

    def chunk(state, hp):
        time.sleep(seconds_per_chunk[min(len(calls), len(seconds_per_chunk) - 1)])
        calls.append(state)
        zero = np.float32(0.0)
        return state + 1, ChunkMetrics(zero, zero, zero, np.int32(0), zero, zero, zero, zero,
                                       np.int64((state + 1) * env_steps_per_chunk), np.bool_(True))

    return types.SimpleNamespace(chunk=chunk), calls
