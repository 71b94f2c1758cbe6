"""A default run, trained again, equals the reference stored before the run driver's redesign.

tests/data/reference_run.npz holds the final training state (every leaf of the checkpointed
TrainState) and the per-chunk figures of log.csv of a tiny CPU run, written by
tests/data/make_reference_run.py with the code before the driver, the hooks and the config by
section. The same config through today's ``run_training`` must give the same bits.
"""

import jax
import numpy as np

from snntd3_jax.checkpoints import RunCheckpoints
from snntd3_jax.config import TrainConfig
from snntd3_jax.training.run_dir import run_training
from snntd3_jax.training.trainer import make_train
from tests.data import make_reference_run as reference
from tests.helpers import DATA


def test_a_default_tiny_run_is_bit_identical_to_the_stored_reference(tmp_path):
    config = TrainConfig.of(**reference.TINY)
    run_dir = tmp_path / "run"
    run_training(config, run_dir, echo=lambda s: None)
    template = jax.eval_shape(make_train(config).init, jax.random.PRNGKey(0), config.hyperparams())
    template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), template)
    checkpoints = RunCheckpoints(run_dir, read_only=True)
    state, _ = checkpoints.restore(template)
    checkpoints.close()
    got = {**reference.state_of(state), **reference.metrics_of(run_dir)}
    want = np.load(DATA / "reference_run.npz")
    assert sorted(got) == sorted(want.files)
    differ = [name for name in want.files if not np.array_equal(want[name], got[name], equal_nan=True)]
    assert not differ, f"{len(differ)} of {len(want.files)} arrays differ, e.g. {differ[:5]}"
    assert np.any(want["state/.learner.critic_updates"] > 0), "the reference must include gradient updates"
