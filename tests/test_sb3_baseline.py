"""The SB3 TD3 baseline script (benchmarks/sb3_baseline.py) runs end to end for a few seconds.

Skipped unless the ``baseline`` extra (stable-baselines3, torch) is installed.
"""

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def baseline(monkeypatch):
    # on sys.path (not loaded from a file spec) so that spawned evaluation workers find it too
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module("sb3_baseline")


def test_main_writes_results(baseline, tmp_path):
    out_json, out_csv = tmp_path / "sb3.json", tmp_path / "sb3.csv"
    result = baseline.main(
        [
            "--budget-s", "3",
            "--eval-every-s", "1.5",
            "--eval-episodes", "2",
            "--final-eval-episodes", "3",
            "--eval-envs", "2",
            "--eval-workers", "0",
            "--device", "cpu",
            "--torch-threads", "1",
            "--seed", "1",
            "--json", str(out_json),
            "--csv", str(out_csv),
            "--quiet",
        ]
    )  # fmt: skip
    saved = json.loads(out_json.read_text())
    for key in ("baseline", "versions", "host", "config", "hyperparameters", "training", "curve", "final_eval", "time_to_0.95"):
        assert key in saved
    train = saved["training"]
    for key in ("train_time_s", "env_steps", "env_steps_per_s", "gradient_steps", "eval_time_s", "final_eval_s"):
        assert key in train
    assert train["stopped_by"] == "budget"
    assert 3.0 <= train["train_time_s"] < 3.0 + 2.0
    assert train["env_steps"] > 0 and train["env_steps_per_s"] > 0
    assert saved["hyperparameters"]["net_arch"] == [400, 300]
    assert saved["hyperparameters"]["batch_size"] == 256
    assert saved["curve"][0]["env_steps"] == 0 and saved["curve"][0]["wall_clock_s"] == 0.0
    final = saved["final_eval"]
    assert final["episodes"] == 3
    for key in ("reached_rate", "held_rate", "median_final_distance_mm"):
        assert 0.0 <= final[key] <= (1.0 if key.endswith("rate") else 1000.0)
    assert saved["time_to_0.95"] is None or saved["time_to_0.95"]["train_time_s"] <= train["train_time_s"]
    assert result["training"]["env_steps"] == train["env_steps"]
    lines = out_csv.read_text().strip().splitlines()
    assert lines[0].startswith("wall_clock_s,env_steps,reached_rate,held_rate,median_final_distance_mm")
    assert len(lines) == 1 + len(saved["curve"]) + 1


def test_worker_pool_matches_in_process(baseline):
    seeds = baseline.episode_seeds(0, 0, 3)
    assert seeds != baseline.episode_seeds(0, 1, 3)  # fresh episodes for each evaluation

    def still(obs):
        return np.zeros((len(obs), 3), np.float32)

    local = baseline.EvalPool(2, 0)
    pooled = baseline.EvalPool(2, 2)
    try:
        a, b = local.run(still, seeds), pooled.run(still, seeds)
    finally:
        local.close()
        pooled.close()
    assert len(a["distance"]) == 3
    for key in ("distance", "reached", "held"):
        np.testing.assert_array_equal(a[key], b[key])
