"""The SB3 TD3 baseline script (benchmarks/sb3_baseline.py) runs end to end for a few seconds.

The end-to-end tests are skipped unless the ``baseline`` extra (stable-baselines3, torch) is
installed; the choice of device and threads is tested without it.
"""

import json

import numpy as np
import pytest

from benchmarks import sb3_baseline


@pytest.fixture
def script():
    # imported as benchmarks.sb3_baseline (not loaded from a file spec), so that spawned evaluation
    # workers, which get this process's sys.path, import it by that name too
    return sb3_baseline


@pytest.fixture
def baseline(script):
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("torch")
    return script


def test_probe_candidates_cover_each_setting_once(script):
    big = script.probe_candidates(cuda_available=True, cores=16)
    assert big == [
        {"device": "cpu", "torch_threads": 16},
        {"device": "cpu", "torch_threads": 1},
        {"device": "cuda", "torch_threads": 0},
    ]
    assert script.probe_candidates(cuda_available=False, cores=1) == [{"device": "cpu", "torch_threads": 1}]


def test_the_fastest_probe_is_chosen_and_failures_are_skipped(script):
    probes = [
        {"device": "cpu", "torch_threads": 16, "env_steps_per_s": 90.0},
        {"device": "cpu", "torch_threads": 1, "env_steps_per_s": 140.0},
        {"device": "cuda", "torch_threads": 0, "env_steps_per_s": None, "error": "CUDA error"},
    ]
    assert script.choose_setting(probes)["torch_threads"] == 1
    probes[2]["env_steps_per_s"] = 150.0
    assert script.choose_setting(probes)["device"] == "cuda"
    with pytest.raises(ValueError, match="CUDA error"):
        script.choose_setting([probes[0] | {"env_steps_per_s": None, "error": "x"}, probes[2] | {"env_steps_per_s": None}])


def test_missing_baseline_extra_is_one_line(script, monkeypatch, capsys):
    import builtins

    real_import = builtins.__import__

    def no_sb3(name, *args, **kwargs):
        if name == "stable_baselines3":
            raise ImportError("No module named 'stable_baselines3'", name="stable_baselines3")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_sb3)
    with pytest.raises(SystemExit) as stop:
        script.main(["--budget-s", "1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "stable_baselines3" in err and "\n" not in err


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
    assert saved["host"]["torch_threads"] == 1 and saved["probe"] is None
    assert saved["host"]["load_average"]["other_work_estimate"] is None or saved["host"]["load_average"]["other_work_estimate"] >= 0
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


def test_probe_settings_pick_one_and_record_all(baseline, tmp_path):
    out_json = tmp_path / "sb3.json"
    baseline.main(
        [
            "--probe-settings", "--probe-s", "2",
            "--budget-s", "2", "--eval-every-s", "100",
            "--eval-episodes", "1", "--final-eval-episodes", "1", "--eval-envs", "1", "--eval-workers", "0",
            "--json", str(out_json), "--quiet",
        ]
    )  # fmt: skip
    saved = json.loads(out_json.read_text())
    probes, chosen = saved["probe"]["probes"], saved["probe"]["chosen"]
    assert len(probes) >= 1 and all(p["env_steps_per_s"] for p in probes)
    best = max(probes, key=lambda p: p["env_steps_per_s"])
    assert chosen == {"device": best["device"], "torch_threads": best["torch_threads"]}
    assert saved["config"]["device"] == chosen["device"]
