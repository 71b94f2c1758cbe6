"""Writes killed at their K-th file operation, run in a process of their own by the fault tests.

    python -m tests.training._killed_writer writes OUT K
        checkpoint 1 of small_state A and the policy of A in OUT (not watched), then, watched,
        checkpoint 2 of state B and the policy of B over that of A
    python -m tests.training._killed_writer train OUT K
        tiny_config() trained into OUT, the save of checkpoint 3 watched

The watched operations are those Python makes on files while orbax and our writers work
(open for writing, mkdir, rename, replace, remove, unlink, rmdir, fsync; orbax's array data
goes through tensorstore between them). K = 0 counts them and prints ``OPS n`` and one line per
operation; K > 0 sends the process SIGKILL just before the K-th, as a crash or ``kill -9``
would stop it; K that is not a number kills it before the first operation whose line contains
K. Prints ``DONE`` if it was not killed.
"""

from __future__ import annotations

import builtins
import os
import signal
import sys
import threading
from pathlib import Path

import jax

WATCHED = ("mkdir", "rename", "replace", "remove", "unlink", "rmdir", "fsync")


class Watch:
    """Counts the watched file operations once ``on`` and kills the process at the ``kill_at``-th."""

    def __init__(self, kill_at: int | str):
        self.kill_at, self.count, self.on, self.seen = kill_at, 0, False, []
        self.lock = threading.Lock()  # orbax works from several threads
        for name in WATCHED:
            setattr(os, name, self._wrap(name, getattr(os, name)))
        real_open = builtins.open

        def watched_open(file, mode="r", *args, **kwargs):
            if any(c in mode for c in "wax+"):
                self._tick("open", file)
            return real_open(file, mode, *args, **kwargs)

        builtins.open = watched_open

    def _wrap(self, name, real):
        def watched(*args, **kwargs):
            self._tick(name, args[0] if args else "")
            return real(*args, **kwargs)

        return watched

    def _tick(self, name: str, target) -> None:
        if not self.on:
            return
        with self.lock:
            self.count += 1
            self.seen.append(f"{name} {str(target)[-60:]}")
            if self.count == self.kill_at or (isinstance(self.kill_at, str) and self.kill_at in f"{name} {target}"):
                os.kill(os.getpid(), signal.SIGKILL)


def writes(out: Path, watch: Watch) -> None:
    from snntd3_jax.checkpoints import RunCheckpoints, write_config
    from snntd3_jax.policy.files import export_policy
    from tests.helpers import small_state, tiny_config

    config = tiny_config()
    write_config(out, config)
    checkpoints = RunCheckpoints(out)
    state_a, state_b = small_state(config, 1.0), small_state(config, 2.0)
    checkpoints.save(1, state_a, {"chunk": 1})
    export_policy(out / "policy", config, state_a.learner.actor_params, info={"fill": 1.0})
    watch.on = True
    checkpoints.save(2, state_b, {"chunk": 2})
    export_policy(out / "policy", config, state_b.learner.actor_params, info={"fill": 2.0})
    watch.on = False
    checkpoints.close()


def train(out: Path, watch: Watch) -> None:
    from snntd3_jax.checkpoints import RunCheckpoints
    from snntd3_jax.training.run_dir import run_training
    from tests.helpers import tiny_config

    real_save, real_finish = RunCheckpoints.save, RunCheckpoints.finish_save

    def save(self, step, *args, **kwargs):
        watch.on = step == 3
        try:
            real_save(self, step, *args, **kwargs)
        finally:
            watch.on = False

    def finish_save(self):  # the last step's checksums are written here, after the final policy
        watch.on = self.pending == 3
        try:
            return real_finish(self)
        finally:
            watch.on = False

    RunCheckpoints.save, RunCheckpoints.finish_save = save, finish_save
    run_training(tiny_config(), out, echo=lambda s: None)


def main() -> None:
    mode, out, kill_at = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    kill_at = int(kill_at) if kill_at.isdigit() else kill_at
    # the test session's settings (tests/conftest.py): float32 matmuls and its compilation cache
    jax.config.update("jax_default_matmul_precision", "highest")
    if os.environ.get("SNNTD3_TEST_XLA_CACHE"):
        jax.config.update("jax_compilation_cache_dir", os.environ["SNNTD3_TEST_XLA_CACHE"])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    watch = Watch(kill_at)
    {"writes": writes, "train": train}[mode](out, watch)
    print(f"OPS {watch.count}")
    for line in watch.seen:
        print(line)
    print("DONE")


if __name__ == "__main__":
    main()
