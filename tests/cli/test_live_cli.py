"""evaluate.py --imu lsl:NAME: option problems in one line, a live run to SIGTERM with its files written."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.cli.test_cli import RELEASED, main_in_process
from tests.helpers import ROOT


def _one_line(code, err, phrase):
    assert code == 2, err
    assert err.startswith("evaluate.py: error: ") and err.strip().count("\n") == 0 and "Traceback" not in err, err
    assert phrase in err, err


def test_live_option_problems_are_one_line(capsys, monkeypatch):
    cases = {
        "--view follows a live stream": ["--imu", "synthetic", "--view"],
        "needs a stream name": ["--imu", "lsl:"],
        "--imu-columns": ["--imu", "lsl:arm", "--imu-columns", "gx,gy,gz"],
    }
    for phrase, args in cases.items():
        _one_line(*main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, *args)[::2], phrase)
    monkeypatch.setitem(sys.modules, "pylsl", None)  # as if not installed
    _one_line(*main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", "lsl:arm")[::2], 'pip install -e ".[live]"')


def test_a_stream_that_never_appears_ends_after_the_timeout(capsys):
    pytest.importorskip("pylsl")
    tic = time.monotonic()
    code, _, err = main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", "lsl:type=NoSuchType", "--lsl-timeout", "0.5")
    _one_line(code, err, "no stream with type 'NoSuchType' appeared within 0.5 s")
    assert time.monotonic() - tic < 30  # the policy's loading included


@pytest.mark.slow  # a live CLI run to SIGTERM (41 s on two cores); the stream: tests/imu/test_live.py
def test_live_run_until_sigterm_writes_json_plot_and_view(tmp_path):
    pytest.importorskip("pylsl")
    sender = subprocess.Popen([sys.executable, "-m", "snntd3_jax.imu.stream", "synthetic", "--holds", "6", "--speed", "2",
                               "--name", "cli-live", "--wait", "120"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    out, plot, view = tmp_path / "live.json", tmp_path / "live.png", tmp_path / "view.gif"
    follower = subprocess.Popen([sys.executable, "evaluate.py", "--checkpoint", str(RELEASED), "--imu", "lsl:cli-live", "--lsl-timeout", "60",
                                 "--json", str(out), "--plot", str(plot), "--view", str(view)],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        lines = []
        for line in follower.stdout:  # follow until it has followed a few seconds of arm movement
            lines.append(line)
            if line.startswith("t ") and float(line.split()[1]) > 8.0:
                break
        follower.send_signal(signal.SIGTERM)
        rest, err = follower.communicate(timeout=120)
    finally:
        sender.kill()
        sender.wait()
    assert follower.returncode == 0, err
    text = "".join(lines) + rest
    assert "calibration: first rest" in text and "stopped: terminated (SIGTERM)" in text, text
    figures = json.loads(out.read_text())
    assert figures["live"]["stop_reason"] == "terminated (SIGTERM)" and figures["steps"] > 500
    assert figures["live"]["timed_samples"] > 0 and "latency_ms_p50" in figures["live"]
    assert plot.stat().st_size > 10_000 and not list(tmp_path.glob(".*.tmp"))
    notes = " ".join(figures["live"]["notes"])
    if "view" not in notes:  # a view that could not render says so; one that could wrote its frames
        from PIL import Image

        with Image.open(view) as gif:
            assert gif.n_frames > 20
    assert os.path.exists(view) or "view" in notes
