"""benchmarks/posture_trap.py: the elbow-up pose it starts from, and one small run (CPU)."""

import importlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from envs import task

ROOT = Path(__file__).resolve().parents[1]
SHOULDER_RANGE = (-1.9, 1.9)  # the MJCF's shoulder range
ELBOW_MAX = 2.8


@pytest.fixture
def trap(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    return importlib.import_module("posture_trap")


@pytest.mark.parametrize("elevation", [20.0, 50.0, 57.0, 60.0])
def test_elbow_up_pose_is_the_nearest_one_with_the_elbow_up(trap, elevation):
    target = trap.target_at(elevation, 0.7, 0.135)
    qpos, distance = trap.elbow_up_pose(target, SHOULDER_RANGE, ELBOW_MAX)
    assert qpos[2] >= 0 and SHOULDER_RANGE[0] <= qpos[1] <= SHOULDER_RANGE[1]
    assert math.isclose(qpos[0], 0.7, abs_tol=1e-9)  # the arm's plane goes through the target
    _, tip = task.forward_kinematics(qpos, np)
    assert math.isclose(distance, float(np.linalg.norm(tip - target)), rel_tol=1e-9)
    # no random elbow-up pose of the whole range, in any yaw, gets closer
    rng = np.random.default_rng(0)
    q = np.stack([rng.uniform(-math.pi, math.pi, 200_000), rng.uniform(*SHOULDER_RANGE, 200_000),
                  rng.uniform(0.0, ELBOW_MAX, 200_000)], axis=-1)
    _, tips = task.forward_kinematics(q, np)
    assert distance <= np.linalg.norm(tips - target, axis=-1).min() + 1e-5


def test_elbow_up_reach_ends_between_55_and_60_degrees_at_the_imu_radius(trap):
    """The shoulder limit stops the elbow-up posture short of the top of the IMU stream's range."""
    near = [trap.elbow_up_pose(trap.target_at(e, 0.0, 0.135), SHOULDER_RANGE, ELBOW_MAX)[1] for e in (55.0, 60.0)]
    assert near[0] < 1e-4 and near[1] > task.SUCCESS_RADIUS
    # the mirrored posture (yaw + pi, shoulder -pi - s, elbow -e) reaches the 60-degree target within the limits
    target = trap.target_at(60.0, 0.0, 0.135)
    up, _ = trap.elbow_up_pose(target, (-math.pi, SHOULDER_RANGE[1]), ELBOW_MAX)  # without the limit
    mirrored = np.array([up[0] + math.pi, -math.pi - up[1], -up[2]])
    assert SHOULDER_RANGE[0] <= mirrored[1] <= SHOULDER_RANGE[1]
    assert np.linalg.norm(task.forward_kinematics(mirrored, np)[1] - target) < 1e-4


def test_a_small_run_writes_its_rows(trap, tmp_path, capsys):
    out = tmp_path / "posture.json"
    argv = ["--checkpoint", f"release={ROOT / 'checkpoints' / 'reacher3d_snn'}", "--elevations", "60",
            "--azimuths", "1", "--steps", "120", "--json", str(out)]
    assert trap.main(argv) == 0
    data = json.loads(out.read_text())
    assert [(r["policy"], r["start"]) for r in data["rows"]] == [("release", "elbow_up"), ("release", "rest")]
    for row in data["rows"]:
        assert row["episodes"] == 1 and 0 <= row["held"] <= row["reached"] <= 1
    rest = data["rows"][1]
    assert rest["held"] == 1  # from rest the released SAN holds a 60-degree target within 1.2 s
    assert "| `release` | rest | 60 deg | 1/1 | 1/1 |" in capsys.readouterr().out


def test_bad_checkpoint_is_one_line(trap, tmp_path, capsys):
    assert trap.main(["--checkpoint", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("posture_trap.py: error:")
