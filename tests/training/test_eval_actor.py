"""RunConfig.eval_actor: which of TD3's two actors a run scores and writes, the training unchanged."""

import jax
import numpy as np
import pytest

from snntd3_jax.checkpoints import RunCheckpoints
from snntd3_jax.policy.loader import load_policy
from snntd3_jax.training.run_dir import run_training
from snntd3_jax.training.trainer import make_train
from tests.helpers import tiny_config


def leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(leaves(a), leaves(b)))


def final_state(run_dir, config):
    template = jax.eval_shape(make_train(config).init, jax.random.PRNGKey(0), config.hyperparams())
    checkpoints = RunCheckpoints(run_dir, read_only=True)
    try:
        return checkpoints.restore(template)[0]
    finally:
        checkpoints.close()


def test_the_target_actor_is_scored_and_written_and_the_training_is_the_same(tmp_path):
    runs = {}
    for which in ("online", "target"):
        config = tiny_config(eval_actor=which)
        summary = run_training(config, tmp_path / which, echo=lambda s: None)
        runs[which] = (summary, final_state(tmp_path / which, config).learner)
    (online_summary, online), (target_summary, target) = runs["online"], runs["target"]
    # evaluations do not feed back into training (no stop rule here): both runs end in one state
    assert same(online, target)
    assert not same(target.actor_params, target.target_actor_params)  # the two actors differ by then
    for which, params in (("online", online.actor_params), ("target", target.target_actor_params)):
        assert same(load_policy(tmp_path / which / "policy").params, params)  # policy/
        assert same(load_policy(tmp_path / which).params, params)  # the run directory: its checkpoint's actor
    # and the evaluations scored the other actor
    assert online_summary["last_eval"]["final_distance_mm_median"] != target_summary["last_eval"]["final_distance_mm_median"]


def test_an_unknown_actor_is_refused():
    with pytest.raises(ValueError, match="eval_actor must be one of online, target"):
        tiny_config(eval_actor="average")
    from snntd3_jax.learner.td3 import LearnerState

    with pytest.raises(ValueError, match="which must be"):  # the learner state's accessor checks too
        LearnerState.actor(None, "average")
