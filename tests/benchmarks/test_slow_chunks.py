"""benchmarks/slow_chunks.py: the training time a run lost to chunks slower than its median one."""

import csv
import json

import pytest

from benchmarks import slow_chunks


def _log(path, seconds, steps_per_chunk=1000):
    path.mkdir()
    with open(path / "log.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["chunk", "env_steps", "env_steps_per_s"])
        writer.writeheader()
        for i, s in enumerate(seconds, 1):
            writer.writerow({"chunk": i, "env_steps": i * steps_per_chunk, "env_steps_per_s": steps_per_chunk / s})


def test_the_time_beyond_the_median_chunk_at_the_start_and_over_the_run(tmp_path, capsys):
    seconds = [1.0, 3.0, 1.5] + [1.0] * 20 + [2.0]  # two slow chunks at the start, one at the end
    _log(tmp_path / "run", seconds)
    assert slow_chunks.chunk_seconds(tmp_path / "run" / "log.csv") == pytest.approx(seconds)
    got = slow_chunks.slow_time(seconds, first=3)
    assert got["median_chunk_s"] == 1.0 and got["chunks"] == 24
    assert got["slow_first_s"] == pytest.approx(2.5) and got["slow_total_s"] == pytest.approx(3.5)
    assert got["train_s"] == pytest.approx(sum(seconds))
    data = slow_chunks.main([str(tmp_path / "run"), "--first", "3", "--json", str(tmp_path / "out.json")])
    assert json.loads((tmp_path / "out.json").read_text()) == data
    assert "| 2.5 s | 3.5 s (13%) |" in capsys.readouterr().out


def test_a_folder_without_a_log_is_named(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit):
        slow_chunks.main([str(tmp_path / "empty")])
    assert "no log.csv in" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no chunks"):
        slow_chunks.slow_time([])
