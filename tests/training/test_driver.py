"""The run driver's own rules, on programs that only sleep and count (nothing compiles)."""

from snntd3_jax.training.driver import run
from tests.helpers import fake_programs, tiny_config


def test_a_time_budget_stops_the_run_once_its_training_seconds_are_spent():
    programs, calls = fake_programs([0.05])
    config = tiny_config(total_steps=10_000, time_budget_s=0.12)
    finished = run(programs, 0, [], config, echo=lambda line: None)
    assert len(calls) == 3 < config.total_chunks  # 0.05 s, 0.10 s, then 0.15 s >= 0.12 s
    assert finished.stop_reason == "time budget of 0.12s of training reached" and finished.meta["train_s"] >= 0.12


def test_a_resumed_run_whose_budget_is_spent_trains_no_more_chunks():
    programs, calls = fake_programs([0.05])
    config = tiny_config(total_steps=10_000, time_budget_s=0.12)
    finished = run(programs, 0, [], config, meta={"chunk": 3, "train_s": 0.15}, echo=lambda line: None)
    assert calls == [] and finished.chunk == 3
    assert finished.stop_reason == "time budget of 0.12s of training already spent"
    more = config.replace(time_budget_s=0.2)  # resumed with a larger budget: trains until it is spent
    finished = run(programs, 0, [], more, meta={"chunk": 3, "train_s": 0.15}, echo=lambda line: None)
    assert len(calls) == 1 and finished.chunk == 4 and finished.meta["train_s"] >= 0.2
