"""The README's CPU quick start (``train.py --preset cpu``) still learns, in a run a few times shorter."""

import jax
import pytest

from snntd3_jax.config import PRESETS, TrainConfig
from snntd3_jax.training.trainer import make_train

STEPS = 3_072_000  # 60 chunks of the preset: about a fifth of what its 330 s of training give on 2 cores


@pytest.mark.slow
def test_the_cpu_preset_learns_to_reach_in_a_fifth_of_its_budget():
    config = TrainConfig.of(**{**PRESETS["cpu"], "total_steps": STEPS, "time_budget_s": 0.0})
    trainer = make_train(config)
    hp, key = config.hyperparams(), jax.random.PRNGKey(1)
    # XLA's default optimisation, not conftest.py's level 0: this test is nearly all training
    train = jax.jit(trainer.train).lower(key, hp).compile({"xla_backend_optimization_level": 3})
    state, metrics = train(key, hp)
    assert bool(metrics.finite.all()) and int(state.env_steps) >= STEPS
    evaluation = jax.jit(lambda p: trainer.evaluate(p, jax.random.PRNGKey(77), hp))(state.learner.actor_params)
    summary = evaluation.summary()
    # the full run reaches 0.9 and holds 0.5 (docs/quickstart.md); a fifth of it reached 0.335 with a median
    # final distance of 12 mm on 2 cores with JAX 0.10, where an untrained actor reaches none and ends ~145 mm away
    assert summary["reached_rate"] >= 0.2 and summary["final_distance_mm_median"] < 25.0, summary
