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


def test_a_confirmed_success_stops_the_run_after_two_evaluations(tmp_path):
    # a 1 m success radius and episodes longer than a hold: every episode reaches and holds, so
    # the first evaluation and its confirmation both succeed and the run stops there
    config = tiny_config(success_radius=1.0, episode_length=60, stop_success=0.9, stop_confirm=True, eval_every=1,
                         total_steps=16 + 4 * 4 * 6)
    lines = []
    summary = run_training(config, tmp_path / "run", echo=lines.append)
    assert summary["chunks"] == 1 and summary["first_success"]["chunk"] == 1
    confirm = summary["first_success"]["confirm"]
    assert confirm["held_rate"] == 1.0 and confirm["episodes"] == config.program.eval_episodes
    # the confirmation drew other targets: its episodes are not the evaluation's
    assert confirm["final_distance_mm_median"] != summary["first_success"]["final_distance_mm_median"]
    assert any("in both evaluations" in line for line in lines)
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["first_success"]["confirm"] == confirm


def test_without_the_option_no_confirmation_runs(tmp_path):
    config = tiny_config(success_radius=1.0, episode_length=60, stop_success=0.9, eval_every=1, total_steps=16 + 4 * 4 * 6)
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    assert summary["chunks"] == 1 and "confirm" not in summary["first_success"]
