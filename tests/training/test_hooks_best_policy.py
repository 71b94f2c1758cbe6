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


def test_a_short_run_writes_its_best_actor_once_at_the_end_and_an_error_still_writes_it(tmp_path, monkeypatch):
    from snntd3_jax.training import hooks

    written = []
    real_write = hooks.write_policy

    def counting_write(policy_dir, config, actor_params, info):
        written.append(info["best_eval"]["chunk"])
        real_write(policy_dir, config, actor_params, info)

    monkeypatch.setattr(hooks, "write_policy", counting_write)
    # checkpoints only at the end and every hour: no write of policy_best falls inside the loop
    config = tiny_config(eval_every=1, total_steps=16 + 4 * 4 * 4, checkpoint_every=0, checkpoint_every_s=3600.0)
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    assert written == [summary["best_eval"]["chunk"]]
    # the actor written at the end is the one of the best chunk, copied before later chunks donated the state
    run_training(config, tmp_path / "cut", echo=lambda s: None, max_chunks=summary["best_eval"]["chunk"])
    for a, b in zip(jax_leaves(load_policy(tmp_path / "cut").params),
                    jax_leaves(load_policy(tmp_path / "run" / "policy_best").params)):
        np.testing.assert_array_equal(a, b)

    # a run that stops on an error after its third chunk keeps its best so far
    written.clear()
    real_csv = hooks.CsvLog.after_chunk

    def failing_csv(self, run, report):
        real_csv(self, run, report)
        if report.chunk == 3:
            raise RuntimeError("a failure in the loop")

    monkeypatch.setattr(hooks.CsvLog, "after_chunk", failing_csv)
    try:
        run_training(config, tmp_path / "failed", echo=lambda s: None)
    except RuntimeError:
        pass
    assert len(written) == 1 and written[0] <= 3
    assert json.loads((tmp_path / "failed" / "policy_best" / "policy.json").read_text())["info"]["best_eval"]["chunk"] == written[0]


def test_checkpoints_by_chunk_write_the_pending_best_with_them(tmp_path, monkeypatch):
    from snntd3_jax.training import hooks

    written = []
    monkeypatch.setattr(hooks, "write_policy", lambda d, c, p, info: written.append(info["best_eval"]["chunk"]))
    config = tiny_config(eval_every=1, total_steps=16 + 4 * 4 * 4, checkpoint_every=2, checkpoint_every_s=0.0)
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    # with chunk 2's checkpoint (the best of chunks 1-2), then with chunk 4's if a later one beat it
    assert 1 <= len(written) <= 2 and written[0] <= 2 and written == sorted(set(written))
    assert written[-1] == summary["best_eval"]["chunk"]
