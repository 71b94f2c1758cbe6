"""benchmarks/posture_trap.py: one small run and a bad checkpoint (CPU); its pose is tested in test_elbow_up_starts.py."""

import json

from benchmarks import posture_trap as trap
from tests.helpers import ROOT


def test_a_small_run_writes_its_rows(tmp_path, capsys):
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


def test_bad_checkpoint_is_one_line(tmp_path, capsys):
    assert trap.main(["--checkpoint", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("posture_trap.py: error:")
