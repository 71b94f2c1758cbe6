"""policy_best/: the actor of the best evaluation, written as the run goes."""

import csv
import json

import jax
import numpy as np

from tests.helpers import tiny_config
from snntd3_jax.training.hooks import score
from snntd3_jax.training.run_dir import run_training
from snntd3_jax.policy.loader import load_policy


def record(chunk, reached, held):
    return {"chunk": chunk, "reached_rate": reached, "held_rate": held}


def test_best_is_the_lower_rate_first_then_held():
    assert score(record(2, 0.96, 0.95)) > score(record(1, 0.99, 0.94))  # min 0.95 beats min 0.94
    assert score(record(2, 0.95, 0.97)) > score(record(1, 0.97, 0.95))  # same min, more held
    assert not score(record(2, 0.96, 0.95)) > score(record(1, 0.96, 0.95))  # a tie keeps the earlier one
    assert not score(record(2, 0.99, 0.90)) > score(record(1, 0.92, 0.92))


def test_best_policy_holds_the_actor_of_the_best_evaluation(tmp_path):
    config = tiny_config(eval_every=1, total_steps=16 + 4 * 4 * 4)
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    meta = json.loads((tmp_path / "run" / "policy_best" / "policy.json").read_text())
    best = meta["info"]["best_eval"]
    assert best == summary["best_eval"]
    # the best of the run's evaluations (one per chunk), the earliest among equals
    with open(tmp_path / "run" / "log.csv") as f:
        evals = [(min(float(r["eval_reached_rate"]), float(r["eval_held_rate"])), float(r["eval_held_rate"]), -int(r["chunk"]))
                 for r in csv.DictReader(f)]
    assert len(evals) == config.total_chunks
    assert -max(evals)[2] == best["chunk"]
    assert not any(path.name.endswith((".partial", ".old")) for path in (tmp_path / "run").iterdir())
    # its parameters are those after that chunk: a run stopped there ends with the same actor
    run_training(config, tmp_path / "cut", echo=lambda s: None, max_chunks=best["chunk"])
    cut = load_policy(tmp_path / "cut").params
    kept = load_policy(tmp_path / "run" / "policy_best").params
    for a, b in zip(jax_leaves(cut), jax_leaves(kept)):
        np.testing.assert_array_equal(a, b)
    if best["chunk"] != config.total_chunks:  # and then differ from the last actor
        last = load_policy(tmp_path / "run" / "policy").params
        assert any(not np.array_equal(a, b) for a, b in zip(jax_leaves(last), jax_leaves(kept)))


def jax_leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]
