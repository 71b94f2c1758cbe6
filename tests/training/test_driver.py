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


def test_the_hooks_time_beyond_their_own_clocks_is_counted_by_hook():
    import time

    from snntd3_jax.training.driver import Hook, timed

    class Slow(Hook):  # 0.03 s of its own work, 0.02 s of it clocked as a write
        def after_chunk(self, run_, report):
            time.sleep(0.01)
            with timed(run_.phases, "write_s"):
                time.sleep(0.02)

    class Quick(Hook):
        pass

    programs, calls = fake_programs([0.0])
    config = tiny_config()
    finished = run(programs, 0, [Slow(), Quick()], config, echo=lambda line: None)
    chunks = len(calls)
    assert chunks == config.total_chunks > 1
    assert finished.phases["write_s"] >= 0.02 * chunks
    # only the unclocked 0.01 s per chunk is the hooks' own, and it is Slow's
    assert 0.01 * chunks <= finished.phases["hooks_s"] < 0.01 * chunks + 0.015
    assert finished.hook_seconds["Slow"] >= 0.01 * chunks > finished.hook_seconds["Quick"]
