"""Following a live stream over the loopback: the file replay's result, real-time pace, bad streams."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pylsl")

from snntd3_jax.imu import imu_targets, replay, synthetic_recording  # noqa: E402
from snntd3_jax.imu.live import LiveConfig, StopFlag, follow_stream  # noqa: E402
from snntd3_jax.imu.lsl import Channel, StreamNotFound, StreamQuery, configure, stream_info  # noqa: E402
from snntd3_jax.imu.recording import ImuFormatError  # noqa: E402
from snntd3_jax.imu.stream import Samples, imu_samples, open_outlet, publish  # noqa: E402
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream  # noqa: E402
from tests.helpers import ROOT  # noqa: E402
from tests.imu import _lsl_sender as sender  # noqa: E402

configure("machine")  # loopback only, liblsl quiet
SHORT = sender.SHORT  # about 5 s of stream
RELEASED = ROOT / "checkpoints" / "reacher3d_snn"


@pytest.fixture(scope="module")
def policy():
    from snntd3_jax.policy.loader import load_policy

    return load_policy(RELEASED).numpy_policy()


_samples, _split = sender.samples, sender.split


def _send(parts, name, *, speed=10.0, pause_s=0.0, linger_s=0.3):
    """A thread publishing ``parts`` (Samples each) one after the other under one stream name
    (``tests.imu._lsl_sender.send``); a test that closes an outlet mid-stream sends from a process
    of its own instead (``_send_process``)."""
    thread = threading.Thread(target=sender.send, args=(parts, name),
                              kwargs={"speed": speed, "pause_s": pause_s, "linger_s": linger_s},
                              daemon=True)
    thread.start()
    return thread


def _send_process(name, *options):
    """``tests.imu._lsl_sender`` in a process of its own, returned once its first outlet is open."""
    proc = subprocess.Popen([sys.executable, "-m", "tests.imu._lsl_sender", name, *options], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    assert first.strip() == "OUTLET", (first, proc.stderr.read() if proc.poll() is not None else "")
    return proc


def _follow(policy, name, **kwargs):
    lines = []
    config = LiveConfig(StreamQuery("name", name), timeout_s=kwargs.pop("timeout_s", 2.0), status=False, **kwargs)
    result = follow_stream(policy, config, StopFlag(), say=lines.append)
    return result, lines


def test_live_follows_like_the_file_replay(policy):
    config = SyntheticConfig(n_holds=4)
    raw, _, _ = synthetic_stream(11, config)
    thread = _send([imu_samples(raw.t, raw.gyr, raw.acc, raw.quat, rate_hz=50.0)], "same", speed=10.0)
    live, lines = _follow(policy, "same")
    thread.join()
    rec, truth = synthetic_recording(seed=11, config=config)
    stream = imu_targets(rec)
    offline = replay(policy, stream.t, stream.targets, stream.holds)
    assert live.replay.steps == offline.steps and live.stream.calibration.description == stream.calibration.description
    np.testing.assert_array_equal(live.stream.holds, stream.holds)
    assert abs(live.replay.tracking_error_mm_median - offline.tracking_error_mm_median) <= 0.5
    np.testing.assert_allclose(live.stream.targets, stream.targets, atol=1e-6)
    assert live.live["stop_reason"].startswith("the stream ended") and live.live["counts"]["received"] == len(raw.t)
    assert any(line.startswith("following 'same'") for line in lines)


def _real_time_run(policy, name):
    sender = subprocess.Popen([sys.executable, "-m", "snntd3_jax.imu.stream", "synthetic", "--holds", "2",
                               "--name", name, "--seed", "4"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    try:
        from pylsl import resolve_byprop

        assert resolve_byprop("name", name, minimum=1, timeout=60.0), sender.stderr.read()  # its start takes seconds
        live, _ = _follow(policy, name, timeout_s=2.0)
    finally:
        sender.wait(timeout=60)
    return live.live


def test_real_time_pace_latency_and_no_drift(policy):
    """A sender in its own process at real time (about 12 s of stream).

    The targets (median 1 ms, p99 5 ms, real-time factor 1.00 +- 0.01, no drift) are what
    benchmarks/live_latency.py measures over ten minutes. Here the suite's other worker
    shares the two cores (compiling XLA programs, starting interpreters, rendering a view)
    and can starve the sender or the follower for tens of milliseconds: the latency bounds
    are twice the targets, the drift bound (50 ms over the run) is what a 0.5 % error of
    pace would exceed, and a run that misses them is repeated once.
    """

    def meets(f):
        return (f["timed_samples"] > 150 and abs(f["real_time_factor"] - 1.0) <= 0.01 and abs(f["lag_drift_ms"]) <= 50.0
                and f["latency_ms_p50"] <= 2.0 and f["latency_ms_p99"] <= 10.0)  # fmt: skip

    figures = _real_time_run(policy, "realtime")
    if not meets(figures):
        figures = _real_time_run(policy, "realtime-again")
    assert meets(figures), figures
    assert 0 < figures["age_ms_p50"] < 20.0, figures  # the sender's stamp to the action, one clock


def test_a_stream_that_stalls_and_one_that_comes_back(policy):
    head, tail = _split(_samples(), 3.0, gap_s=0.0)
    thread = _send([head, tail], "stall", speed=2.0, pause_s=2.5)  # slow enough for a busy host to keep up
    stalled, lines = _follow(policy, "stall", timeout_s=4.0)
    thread.join()
    assert any("stalled for" in note and "resumed" in note for note in stalled.live["notes"]), stalled.live
    assert any("no sample for 1 s" in line for line in lines)

    # the outlet closes and reopens; 0.1 s of samples is lost. From a process of its own: liblsl can
    # crash a process whose outlet is destroyed while an inlet of the same process reads from it
    proc = _send_process("reopen", "--speed", "5", "--pause-s", "0.5", "--split-s", "3.0", "--gap-s", "0.1", "--reopen")
    back, _ = _follow(policy, "reopen", timeout_s=6.0)  # a busy host takes seconds to discover the new outlet
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0 and out.strip() == "DONE", err
    assert back.live["reconnections"] == 1 and any("came back" in note for note in back.live["notes"]), back.live
    assert back.live["counts"]["gaps"] == 1 and back.stream.t[-1] > 4.0  # bridged, followed to the end


def test_samples_out_of_order_with_gaps_and_nan_are_bridged(policy):
    s = _samples()
    t, values = s.t.copy(), s.values.copy()
    values[150, 0] = np.nan
    t[160], t[161] = t[161], t[160]  # swapped: the later one is dropped
    keep = np.ones(len(t), dtype=bool)
    keep[180:190] = False  # a gap of 0.2 s
    damaged = Samples(t[keep], values[keep], s.channels, s.rate_hz)
    thread = _send([damaged], "damaged", speed=5.0)
    live, _ = _follow(policy, "damaged")
    thread.join()
    counts = live.live["counts"]
    assert (counts["nan"], counts["out_of_order"], counts["gaps"], counts["long_gaps"]) == (1, 1, 1, 0), counts
    assert len(live.live["notes"]) == 3 and live.replay.steps > 400


def _bare_outlet(name, channels, stream_type="IMU", fmt="double64", n=6):
    from pylsl import StreamInfo, StreamOutlet

    if channels is None:
        return StreamOutlet(StreamInfo(name, stream_type, n, 50.0, fmt, f"test-{name}"))
    return StreamOutlet(stream_info(name, stream_type, channels, 50.0, f"test-{name}"))


def test_streams_that_cannot_be_followed_end_in_one_line(policy):
    eeg = [Channel(label) for label in ("Fp1", "Fp2", "C3", "C4", "P3", "P4")]
    cases = {
        "not an IMU stream": _bare_outlet("eeg", eeg, "EEG"),
        "without channel labels": _bare_outlet("bare", None),
        "missing channel(s) ax, ay, az": _bare_outlet("three", [Channel(f"gyro_{a}", "rad/s") for a in "xyz"]),
        "carries text": _bare_outlet("markers", None, "Markers", "string", 1),
    }
    for (phrase, outlet), name in zip(cases.items(), ("eeg", "bare", "three", "markers")):
        with pytest.raises(ImuFormatError) as err:
            _follow(policy, name)
        text = str(err.value)
        assert phrase in text and "\n" not in text and text.startswith(f"lsl:{name}: "), text
        del outlet
    tic = time.monotonic()
    with pytest.raises(StreamNotFound, match="no stream with name 'nowhere' appeared within 0.5 s"):
        _follow(policy, "nowhere", timeout_s=0.5)
    assert time.monotonic() - tic < 15.0  # the timeout, not a hang (the rest: setting up on a busy host)


def test_a_stream_that_goes_silent_stops_with_the_results_so_far(policy):
    head, _ = _split(_samples(), 4.0)
    from pylsl import local_clock

    outlet = open_outlet(head, "silent", source_id="test-silent")

    def run():
        outlet.wait_for_consumers(10.0)
        publish(outlet, head, speed=5.0, start=local_clock())

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    live, _ = _follow(policy, "silent", timeout_s=1.0)  # the outlet stays open, silent
    thread.join()
    assert live.live["stop_reason"] == "no sample for 1 s" and live.stream.t[-1] > 3.5 and live.replay.steps > 300
    outlet = None  # closes it


def test_units_from_the_data_or_the_options(policy):
    """A stream in deg/s and g without units in its metadata: the accelerometer is detected, the
    gyroscope is assumed rad/s unless the option says deg/s (then the result equals the SI stream's)."""
    raw, _, _ = synthetic_stream(3, SHORT)
    myo = imu_samples(raw.t, raw.gyr, raw.acc, None, rate_hz=50.0, units="myo")

    def follow(name, **kwargs):
        def run():
            outlet = open_outlet(myo, name, source_id=f"test-{name}", units=False)
            outlet.wait_for_consumers(10.0)
            publish(outlet, myo, speed=5.0)
            time.sleep(0.3)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        try:
            return _follow(policy, name, **kwargs)
        finally:
            thread.join()

    from snntd3_jax.imu.io import CsvOptions

    told, _ = follow("told", units=CsvOptions(gyro_unit="deg/s"))
    assert "gyroscope deg/s (option)" in told.layout and "accelerometer g (detected" in told.layout
    rec, _ = synthetic_recording(seed=3, config=SHORT)
    np.testing.assert_allclose(told.stream.targets, imu_targets(rec).targets, atol=1e-6)
