"""The Evaluator's keys: each evaluation's is its chunk's fold of the run's evaluation key (its
confirmation's folded once more), and the first fold is compiled on a thread of its own when the
run starts, not in the loop's first evaluation."""

from types import SimpleNamespace

import jax
import numpy as np

from tests.helpers import tiny_config
from snntd3_jax.training.hooks import CONFIRM_FOLD, Evaluator, eval_key


class Outcome:
    """What the evaluation program returns, as far as the Evaluator reads it."""

    def __init__(self, rate: float):
        self.rate = rate

    def summary(self):
        return {"reached_rate": self.rate, "held_rate": self.rate, "final_distance_mm_median": 1.0}


def test_each_evaluation_draws_its_chunks_key_and_the_first_fold_is_warmed_beside_the_loop():
    config = tiny_config(eval_every=1, stop_success=0.9, stop_confirm=True, eval_gate=0.0)
    keys, rates = [], iter([0.5, 0.95, 0.95])  # chunk 1 misses, chunk 2 succeeds and is confirmed

    def evaluate(params, key, hp):
        keys.append(np.asarray(key))
        return Outcome(next(rates))

    stops = []
    run = SimpleNamespace(config=config, meta={"evals": [], "first_success": None}, hp=None, echo=lambda line: None,
                          programs=SimpleNamespace(evaluate=evaluate), policy_params=lambda: None,
                          request_stop=stops.append)
    evaluator = Evaluator()
    evaluator.start(run)
    assert evaluator.warm.name == "snntd3-eval-keys"
    for chunk in (1, 2):
        row = {"episodes": 1, "held_rate": 1.0, "env_steps": chunk * 100, "wall_s": 1.0, "train_s": 1.0}
        evaluator.after_chunk(run, SimpleNamespace(chunk=chunk, final=False, row=row, evaluation=None))
        assert not evaluator.warm.is_alive()  # the loop waited for it (it ran in the background)
    base = eval_key(config)
    expected = [jax.random.fold_in(base, 1), jax.random.fold_in(base, 2),
                jax.random.fold_in(jax.random.fold_in(base, 2), CONFIRM_FOLD)]
    assert len(keys) == 3 and all(np.array_equal(k, np.asarray(e)) for k, e in zip(keys, expected))
    assert run.meta["first_success"]["chunk"] == 2 and len(stops) == 1
