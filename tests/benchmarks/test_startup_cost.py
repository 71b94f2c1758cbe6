"""benchmarks/startup_cost.py on the CPU: fresh processes, their exit apart, a failed probe in its row."""

import json

import pytest

from benchmarks import startup_cost


def test_probes_time_fresh_processes_and_their_exit(monkeypatch, tmp_path):
    # a probe that sleeps 0.3 s before its last line and one that holds its exit 0.3 s
    monkeypatch.setitem(startup_cost.PROBES, "slow start", "import time; time.sleep(0.3)")
    monkeypatch.setitem(startup_cost.PROBES, "slow exit",
                        "import atexit, time; atexit.register(time.sleep, 0.3)")
    monkeypatch.setitem(startup_cost.PROBES, "broken", "raise SystemExit('no such module')")
    out = tmp_path / "startup.json"
    startup_cost.main(["--probe", "slow start", "--probe", "slow exit", "--probe", "broken", "--repeats", "2",
                       "--json", str(out)])
    rows = {r["probe"]: r for r in json.loads(out.read_text())["rows"]}
    assert list(rows) == ["python", "slow start", "slow exit", "broken"]  # the bare interpreter comes first
    assert rows["slow start"]["above_python_s"] == pytest.approx(0.3, abs=0.2) and rows["slow start"]["exit_s"] < 0.2
    assert rows["slow exit"]["exit_s"] == pytest.approx(0.3, abs=0.2)
    assert "no such module" in rows["broken"]["error"] and "wall_s" not in rows["broken"]
    text = startup_cost.render_markdown(json.loads(out.read_text()))
    assert "| broken |" in text and "failed: " in text and "Median of 2 fresh processes" in text


def test_a_repeat_count_below_one_is_refused():
    with pytest.raises(SystemExit):
        startup_cost.main(["--repeats", "0"])
