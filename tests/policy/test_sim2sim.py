"""Sim-to-sim (snntd3_jax/policy/sim2sim.py): the same episodes on MJX and classic MuJoCo."""

import numpy as np
import pytest

from benchmarks import sim2sim_table as cli
from envs import Reacher3DEnv, task
from snntd3_jax.policy import sim2sim
from snntd3_jax.policy.loader import load_policy
from tests.helpers import ROOT

RELEASED = ROOT / "checkpoints" / "reacher3d_snn"
EPISODES, LENGTH = 3, 12


@pytest.fixture(scope="module")
def policy():
    return load_policy(RELEASED)


@pytest.fixture(scope="module")
def result(policy):
    def act(obs):
        return policy.module.apply(policy.params, obs, policy.neuron)

    return sim2sim.run_sim2sim(act, EPISODES, seed=4, episode_length=LENGTH, chunk=2)  # two classic chunks


def test_episodes_are_drawn_once_per_seed_in_float32_values():
    qpos, target = sim2sim.draw_episodes(50, seed=9)
    again, _ = sim2sim.draw_episodes(50, seed=9)
    other, _ = sim2sim.draw_episodes(50, seed=10)
    np.testing.assert_array_equal(qpos, again)
    assert not np.array_equal(qpos, other)
    np.testing.assert_array_equal(qpos, qpos.astype(np.float32))  # no rounding left for MJX to do
    np.testing.assert_array_equal(target, target.astype(np.float32))
    radius = np.linalg.norm(target - np.asarray(task.SHOULDER), axis=1)
    assert np.all(radius > task.TARGET_R_MIN - 1e-6) and np.all(radius < task.TARGET_R_MAX + 1e-6)
    assert np.all(target[:, 2] >= task.TARGET_MIN_HEIGHT - 1e-6)


def test_both_backends_start_from_the_same_states(result):
    m0, c0 = result.mjx.observations[:, 0], result.classic.observations[:, 0]
    assert result.mjx.observations.shape == result.classic.observations.shape == (EPISODES, LENGTH + 1, 18)
    np.testing.assert_allclose(m0, c0, atol=1e-6)  # float32 against float64 arithmetic, same numbers in
    expected_target = (result.target - np.asarray(task.SHOULDER)) / task.REACH
    np.testing.assert_allclose(m0[:, 9:12], expected_target, atol=1e-6)
    np.testing.assert_allclose(m0[:, 0:3], np.cos(result.start_qpos), atol=1e-6)
    assert np.min(np.abs(m0[0] - m0[1])) >= 0 and np.max(np.abs(m0[0] - m0[1])) > 0.01  # distinct episodes


def test_same_policy_keeps_the_runs_together_and_a_wrong_target_shows(result, policy):
    assert np.max(result.divergence[:, 1]) < 1e-4  # one step of the same action on the same state
    assert np.all(np.any(result.mjx.observations[:, -1] != result.mjx.observations[:, 0], axis=-1))  # the arm moved

    def act(obs):
        return policy.numpy_policy()(obs)

    moved = result.target.copy()
    moved[0, 2] += 0.02  # one episode on another target
    shifted = sim2sim.run_classic(lambda: Reacher3DEnv(episode_length=2), act, result.start_qpos, moved)
    gap = np.max(np.abs(shifted.observations[:, 0] - result.mjx.observations[:, 0]), axis=-1)
    assert gap[0] > 0.1 and np.all(gap[1:] < 1e-6)


def test_agreement_counts_add_up(result):
    summary = result.summary()
    for field in ("reached", "held"):
        table = summary["agreement"][field]
        assert sum(table.values()) == EPISODES
        assert table["both"] + table["only_mjx"] == int(np.sum(getattr(result.mjx, field)))
        assert table["both"] + table["only_classic"] == int(np.sum(getattr(result.classic, field)))
        same = (table["both"] + table["neither"]) / EPISODES
        assert summary["agreement"][f"{field}_same_rate"] == pytest.approx(same)
    assert summary["mjx"]["failed_episodes"] == summary["classic"]["failed_episodes"] == 0
    assert set(summary["observation_divergence"]["by_step"]) == {"0", "1", "10"}


def test_cli_bad_checkpoint_is_one_line(tmp_path, capsys):
    assert cli.main(["--checkpoint", str(tmp_path / "none"), "--episodes", "2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "checkpoint not found" in err and "\n" not in err
    assert cli.main(["--checkpoint", str(RELEASED), "--episodes", "0"]) == 2


def test_cli_json_is_small_and_renders_its_figures(result):
    """What --json keeps: the summary and one 0/1 character per episode and flag, no observations."""
    import json

    summary = {**result.summary(), "per_episode": cli.episode_flags(result)}
    flags = summary["per_episode"]
    assert flags["mjx_held"] == "".join("1" if h else "0" for h in result.mjx.held)
    assert flags["classic_reached"] == "".join("1" if r else "0" for r in result.classic.reached)
    assert set(flags) == {"mjx_reached", "mjx_held", "classic_reached", "classic_held"}
    assert len(json.dumps(summary)) < 4000  # 3 episodes of 13 x 18 observations would not fit
    text = cli.render_markdown(json.loads(json.dumps(summary)))
    rates = next(line for line in text.splitlines() if line.startswith("| held rate |"))
    assert rates == f"| held rate | {np.mean(result.mjx.held):.3f} | {np.mean(result.classic.held):.3f} |"
    table = summary["agreement"]["reached"]
    counts = " | ".join(str(table[k]) for k in ("both", "only_mjx", "only_classic", "neither"))
    assert f"| reached | {counts} |" in text
    assert f"{EPISODES} episodes (seed 4, {LENGTH} steps" in text
