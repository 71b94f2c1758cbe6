"""Writes tests/data/reference_run.npz: a tiny CPU training run's final state and metrics.

The redesign of the run driver (issue: one driver, a config by layer) must leave a default
run bit for bit as it was; this file holds what the code before it produced, and
tests/training/test_reference_run.py trains the same config again and compares. Run it again only
when a change of behaviour is meant, and say so in the commit:

    XLA_FLAGS="--xla_cpu_multi_thread_eigen=true --xla_backend_optimization_level=0" \
        python tests/data/make_reference_run.py

The bits of a float training run depend on the CPU as well as on the code: XLA compiles for the
host's vector units and cache sizes, and two CPUs of the same instruction set can order a sum
differently (on two 2-core development machines the same code gave parameters 1.4e-6 apart
after 4 chunks). So the file also stores ``meta/machine``, the CPU and JAX it was written with;
the test demands the same bits on such a machine and, elsewhere, the same integers, keys and
flags exactly and every float within 1e-5.
"""

from __future__ import annotations

import csv
import hashlib
import platform
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

HERE = Path(__file__).resolve().parent
# the log's columns that do not depend on the wall clock
METRIC_COLUMNS = ("chunk", "env_steps", "critic_loss", "actor_loss", "q_mean", "episodes", "episode_return",
                  "reached_rate", "held_rate", "final_distance_mm", "eval_reached_rate", "eval_held_rate",
                  "eval_final_distance_mm")
TINY = dict(num_envs=4, hidden=16, timesteps=2, batch_size=16, updates_per_iter=2, buffer_size=256,
            warmup_steps=16, iters_per_chunk=4, total_steps=16 + 4 * 4 * 3, eval_every=2, eval_episodes=4,
            checkpoint_every=1, episode_length=20,
            # the defaults before 2026-12 where today's differ in behaviour: the reference is a run of those
            n_step=1, exploration_noise_min=0.0, exploration_noise_max=0.0, network_precision="highest",
            triton_gemm=True, stop_success=0.0, stop_confirm=False, eval_actor="online")


def machine() -> str:
    """What a float run's bits depend on besides the code: the CPU (model, flags, cache) and JAX."""
    import jaxlib

    cpu = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            cpu.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    flags = hashlib.sha256(cpu.get("flags", cpu.get("Features", "")).encode()).hexdigest()[:12]
    return (f"{platform.machine()} {cpu.get('model name', platform.processor())} cache {cpu.get('cache size', '?')} "
            f"flags {flags}; jax {jax.__version__} jaxlib {jaxlib.__version__}")


def metrics_of(run_dir: Path) -> dict[str, np.ndarray]:
    with open(run_dir / "log.csv") as f:
        rows = list(csv.DictReader(f))
    return {f"log/{c}": np.array([float(r[c]) if r[c] != "" else np.nan for r in rows]) for c in METRIC_COLUMNS}


def state_of(state) -> dict[str, np.ndarray]:
    flat = jax.tree_util.tree_flatten_with_path(state)[0]
    return {f"state/{jax.tree_util.keystr(path)}": np.asarray(leaf) for path, leaf in flat}


def main() -> None:
    jax.config.update("jax_default_matmul_precision", "highest")
    from snntd3_jax.checkpoints import RunCheckpoints
    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training.run_dir import run_training
    from snntd3_jax.training.trainer import make_train

    config = TrainConfig.of(**TINY)
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = Path(tmp) / "run"
        run_training(config, run_dir, echo=lambda s: None)
        trainer = make_train(config)
        template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), config.hyperparams())
        template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), template)
        checkpoints = RunCheckpoints(run_dir, read_only=True)
        state, _ = checkpoints.restore(template)
        checkpoints.close()
        arrays = {**state_of(state), **metrics_of(run_dir), "meta/machine": np.array(machine())}
    np.savez_compressed(HERE / "reference_run.npz", **arrays)
    print(f"wrote {len(arrays)} arrays to {HERE / 'reference_run.npz'}", file=sys.stderr)


if __name__ == "__main__":
    main()
