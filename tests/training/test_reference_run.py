"""A default run, trained again, equals the reference stored before the run driver's redesign.

tests/data/reference_run.npz holds the final training state (every leaf of the checkpointed
TrainState) and the per-chunk figures of log.csv of a tiny CPU run, written by the code before
the driver, the hooks and the config by section (tests/data/make_reference_run.py), with the
machine it ran on. The same config through today's ``run_training`` must give the same bits on
that machine; on another CPU or JAX, where XLA may order a float sum differently, the same
integers, PRNG keys and flags and every float within 1e-5.
"""

import jax
import numpy as np

from snntd3_jax.checkpoints import RunCheckpoints
from snntd3_jax.config import TrainConfig
from snntd3_jax.training.run_dir import run_training
from snntd3_jax.training.trainer import make_train
from tests.data import make_reference_run as reference
from tests.helpers import DATA

FLOAT_TOLERANCE = dict(rtol=1e-5, atol=1e-5)  # machine differences measured: at most 1.4e-6


def _differ(want, got, exact: bool) -> list[str]:
    out = []
    for name in want.files:
        if name.startswith("meta/"):
            continue
        a, b = want[name], got[name]
        if exact or a.dtype.kind != "f":
            same = a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
        else:
            same = a.dtype == b.dtype and np.allclose(a, b, equal_nan=True, **FLOAT_TOLERANCE)
        if not same:
            out.append(name)
    return out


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
    assert sorted(got) == sorted(n for n in want.files if not n.startswith("meta/"))
    exact = str(want["meta/machine"]) == reference.machine()
    differ = _differ(want, got, exact)
    how = "bit for bit" if exact else f"to {FLOAT_TOLERANCE} on another machine than {want['meta/machine']}"
    assert not differ, f"{len(differ)} of {len(want.files) - 1} arrays differ ({how}), e.g. {differ[:5]}"
    assert np.any(want["state/.learner.critic_updates"] > 0), "the reference must include gradient updates"


def test_the_comparison_tells_float_noise_from_a_changed_run():
    """The tolerance of another machine lets ULP-level float noise through and nothing more."""
    want = np.load(DATA / "reference_run.npz")
    floats = [n for n in want.files if want[n].dtype.kind == "f" and want[n].size and np.any(want[n] != 0)]
    ints = [n for n in want.files if want[n].dtype.kind in "iub" and not n.startswith("meta/")]
    noisy = {n: want[n] for n in want.files}
    noisy[floats[0]] = np.nextafter(want[floats[0]], np.inf)  # one ULP on every value
    assert _differ(want, _Npz(noisy), exact=False) == []
    assert _differ(want, _Npz(noisy), exact=True) == [floats[0]]
    changed = dict(noisy)
    changed[floats[0]] = want[floats[0]] * 1.001 + 1e-4  # what a changed update would leave, and less
    assert _differ(want, _Npz(changed), exact=False) == [floats[0]]
    flipped = {n: want[n] for n in want.files}
    flipped[ints[0]] = want[ints[0]] + 1 if want[ints[0]].dtype.kind != "b" else ~want[ints[0]]
    assert _differ(want, _Npz(flipped), exact=False) == [ints[0]]


class _Npz(dict):
    """A dict that reads like np.load's result (``files``, ``[name]``)."""

    @property
    def files(self):
        return list(self)
