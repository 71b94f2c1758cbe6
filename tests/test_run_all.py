"""benchmarks/run_all.py renders its tables from the stages' JSON files (no GPU needed)."""

import importlib
import json
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def run_all(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module("run_all")


def _write(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj))


def _run(out: Path, name: str, actor: str, seed: int, first_success: dict | None, eval_json: dict | None) -> None:
    run = out / "runs" / name
    _write(run / "config.json", {"actor": actor, "seed": seed})
    _write(run / "summary.json", {"compile_s": 50.0, "wall_s": 300.0, "env_steps": 9_000_000,
                                  "first_success": first_success, "last_eval": None})
    if eval_json:
        _write(run / "eval.json", eval_json)


def test_render_computes_ratios_and_median(run_all, tmp_path):
    _write(tmp_path / "scan.json", {"rows": [
        {"members": 1, "chunk_s": 0.10, "memory_per_member_mib": 200.0, "compile_s": 60.0},
        {"members": 16, "chunk_s": 0.15, "memory_per_member_mib": 100.0, "compile_s": 70.0},
    ]})
    _write(tmp_path / "throughput.json", {"rows": [
        {"actor": "snn", "num_envs": 1024, "env_steps_per_s": 250_000.0, "updates_per_s": 1953.0, "compile_s": 40.0},
    ]})
    good = {"reached_rate": 0.98, "held_rate": 0.96, "final_distance_mm_median": 1.3}
    _run(tmp_path, "snn_seed1", "snn", 1, {"wall_s": 120.0, "train_s": 50.0, "env_steps": 4_000_000}, good)
    _run(tmp_path, "snn_seed2", "snn", 2, {"wall_s": 200.0, "train_s": 90.0, "env_steps": 7_000_000}, None)
    _run(tmp_path, "snn_seed3", "snn", 3, None, None)  # never reached 0.95
    _run(tmp_path, "mlp_seed1", "mlp", 1, None, None)

    text = run_all.render(tmp_path)

    assert "| 16 | 0.150 | 1.50 | 100 | 70.0 |" in text  # time(16) / time(1)
    assert "| snn | 1,024 | 250.0k | 1,953 | 40.0 |" in text
    assert "| snn_seed1 | 50.0 | 120.0 | 50.0 | 4.00M | 0.980 / 0.960 / 1.30 |" in text
    assert "not reached (9.00M)" in text
    # median over the three SAN seeds, the one that never got there counted as slower than all
    assert "2 of 3 seeds reached it; median wall-clock 200.0 s" in text


def test_median_not_reached_when_most_seeds_fail(run_all, tmp_path):
    _run(tmp_path, "snn_seed1", "snn", 1, {"wall_s": 120.0, "train_s": 50.0, "env_steps": 4_000_000}, None)
    _run(tmp_path, "snn_seed2", "snn", 2, None, None)
    _run(tmp_path, "snn_seed3", "snn", 3, None, None)
    assert "1 of 3 seeds reached it; median wall-clock not reached" in run_all.render(tmp_path)


def test_evaluate_stage_evaluates_the_returned_policy(run_all, tmp_path):
    """A run that came back from the GPU without its orbax checkpoints (only policy/) gets eval.json."""
    import argparse
    import shutil

    released = Path(__file__).resolve().parents[1] / "checkpoints" / "reacher3d_snn"
    run = tmp_path / "runs" / "snn_seed1"
    shutil.copytree(released, run / "policy", ignore=shutil.ignore_patterns("*.png", "*.csv", "README.md"))
    run_all.stage_evaluate(argparse.Namespace(eval_episodes=4), tmp_path)
    result = json.loads((run / "eval.json").read_text())
    assert result["episodes"] == 4
    assert 0.0 <= result["held_rate"] <= result["reached_rate"] <= 1.0
