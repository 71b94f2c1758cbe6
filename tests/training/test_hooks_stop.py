"""stop_confirm: a run stops (and counts its first success) only when a second evaluation on
fresh targets also reaches stop_success."""

import json

from tests.helpers import tiny_config
from snntd3_jax.training.hooks import confirmed_score
from snntd3_jax.training.run_dir import run_training


def test_the_lower_of_evaluation_and_confirmation_decides():
    first = {"reached_rate": 0.97, "held_rate": 0.96}
    assert confirmed_score(first) == 0.96
    assert confirmed_score({**first, "confirm": {"reached_rate": 0.99, "held_rate": 0.94}}) == 0.94
    assert confirmed_score({**first, "confirm": {"reached_rate": 0.93, "held_rate": 0.98}}) == 0.93
    assert confirmed_score({**first, "confirm": {"reached_rate": 0.99, "held_rate": 0.99}}) == 0.96


# a 1 m success radius and episodes longer than a hold (60 steps, chunks of 30): every episode
# that runs its length holds; one compiled program serves every test here (the rest are run fields)
HELD = dict(success_radius=1.0, episode_length=60, iters_per_chunk=30, eval_every=1)


def test_a_confirmed_success_stops_the_run_after_two_evaluations(tmp_path):
    # every evaluation episode reaches and holds, so the first evaluation and its confirmation
    # both succeed and the run stops there
    config = tiny_config(**HELD, stop_success=0.9, stop_confirm=True, total_steps=4 * 30 * 6,
                         checkpoint_every=0, checkpoint_every_s=1e9)  # no checkpoint but the last
    lines = []
    summary = run_training(config, tmp_path / "run", echo=lines.append)
    assert summary["chunks"] == 1 and summary["first_success"]["chunk"] == 1
    confirm = summary["first_success"]["confirm"]
    assert confirm["held_rate"] == 1.0 and confirm["episodes"] == config.program.eval_episodes
    # the confirmation drew other targets: its episodes are not the evaluation's
    assert confirm["final_distance_mm_median"] != summary["first_success"]["final_distance_mm_median"]
    assert any("in both evaluations" in line for line in lines)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["first_success"]["confirm"] == confirm
    # the stop came from a hook, so the last checkpoint is written at the end: clocked as a write
    assert (tmp_path / "run" / "checkpoints" / "1").is_dir()
    assert summary["hooks_s_each"]["Checkpointer"] < 0.02 < summary["write_s"]


def test_without_the_option_no_confirmation_runs(tmp_path):
    config = tiny_config(**HELD, stop_success=0.9, total_steps=4 * 30 * 6)
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    assert summary["chunks"] == 1 and "confirm" not in summary["first_success"]


def evaluated_chunks(run_dir):
    import csv

    with open(run_dir / "log.csv") as f:
        return [int(r["chunk"]) for r in csv.DictReader(f) if r["eval_reached_rate"] != ""]


def test_evaluations_wait_for_the_training_episodes_to_hold_the_gate(tmp_path):
    import csv

    # the first training episodes (staggered starts) end before a hold can, later ones hold
    config = tiny_config(**HELD, stop_success=0.9, eval_gate=0.5, total_steps=4 * 30 * 8)
    lines = []
    summary = run_training(config, tmp_path / "held", echo=lines.append)
    with open(tmp_path / "held" / "log.csv") as f:
        rows = list(csv.DictReader(f))
    opened = next(int(r["chunk"]) for r in rows if int(r["episodes"]) > 0 and float(r["held_rate"]) >= 0.5)
    assert opened > 1 and any(int(r["episodes"]) > 0 for r in rows[:opened - 1])  # episodes ended before it, unheld
    # the first chunk whose training episodes held the gate opens it, is evaluated and stops the run
    assert evaluated_chunks(tmp_path / "held") == [opened] == [summary["first_success"]["chunk"]]
    assert summary["chunks"] == opened < config.total_chunks
    assert sum("evaluating from here on" in line for line in lines) == 1
    # a run that ends before that chunk is evaluated only at its end; without the gate its first
    # chunk is evaluated, and since the evaluation's own full episodes all hold, that stops it there
    short = config.replace(total_steps=4 * 30 * (opened - 1))  # (opened - 1) whole chunks
    run_training(short, tmp_path / "short", echo=lambda s: None)
    assert evaluated_chunks(tmp_path / "short") == [opened - 1]
    ungated = run_training(short.replace(eval_gate=0.0), tmp_path / "ungated", echo=lambda s: None)
    assert evaluated_chunks(tmp_path / "ungated") == [1] and ungated["first_success"]["chunk"] == 1
