"""The file pipeline sample by sample (no LSL): the same targets as imu_targets, bridging counted."""

import re

import numpy as np
import pytest

from snntd3_jax.imu import imu_targets, synthetic_recording
from snntd3_jax.imu.channels import layout_from_channels, parse_stream_columns
from snntd3_jax.imu.fusion import RestDetector, rest_windows
from snntd3_jax.imu.holds import HoldCounter, detect_holds
from snntd3_jax.imu.lsl import Channel, parse_source
from snntd3_jax.imu.mapping import TargetMap, orientation_to_targets
from snntd3_jax.imu.online import OnlineTargets, StreamStop, UniformClock
from snntd3_jax.imu.recording import ImuFormatError
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream

CONFIG = SyntheticConfig(n_holds=4)


@pytest.fixture(scope="module")
def raw():
    stream, _, _ = synthetic_stream(5, CONFIG)
    return stream


def _follow(raw, stamps=None, **kwargs):
    """Feeds the raw stream sample by sample; (OnlineTargets, rows in arrival order, raw index of the first row)."""
    clock, online = UniformClock(CONFIG.rate_hz), OnlineTargets(CONFIG.rate_hz, **kwargs)
    stamps = raw.t if stamps is None else stamps
    rows, first = [], None
    for i in range(len(raw.t)):
        for sample in clock.push(stamps[i], raw.gyr[i], raw.acc[i], raw.quat[i]):
            got = online.push(*sample)
            if got and first is None:
                first = i
            rows += got
    return online, rows, first


def test_rest_detector_reproduces_rest_windows(raw):
    still, mean = rest_windows(raw.gyr, raw.acc, 50.0)
    detector = RestDetector(50.0)
    online = [detector.update(g, a) for g, a in zip(raw.gyr, raw.acc)]
    assert still.any() and not still.all()
    np.testing.assert_array_equal(still, [s for s, _ in online])
    np.testing.assert_array_equal(mean, np.array([m for _, m in online]))


def test_uniform_clock_matches_the_file_reader(raw):
    rec, _ = synthetic_recording(seed=5, config=CONFIG)
    clock = UniformClock(CONFIG.rate_hz)
    rows = [row for i in range(len(raw.t)) for row in clock.push(raw.t[i], raw.gyr[i], raw.acc[i], raw.quat[i])]
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), rec.gyr)
    np.testing.assert_array_equal(np.array([r[2] for r in rows]), rec.acc)
    np.testing.assert_allclose(np.array([r[3] for r in rows]), rec.quat, atol=1e-12)


@pytest.mark.parametrize("method,calibration", [("kalman", "auto"), ("complementary", "rest"), ("device", "start:1"), ("kalman", "none")])
def test_online_targets_equal_the_file_pipeline(raw, method, calibration):
    rec, _ = synthetic_recording(seed=5, config=CONFIG)
    offline = imu_targets(rec, method=method, calibration=calibration)
    # the stream's own clock: LSL timestamps, seconds since some origin
    online, rows, first = _follow(raw, 4321.5 + (raw.t - raw.t[0]), method=method, calibration=calibration)
    result = online.result()
    assert len(rows) == rec.n and first is not None
    np.testing.assert_allclose(result.targets, offline.targets, atol=1e-9)
    np.testing.assert_allclose(np.array([r[2] for r in rows]), offline.targets, atol=1e-9)
    np.testing.assert_array_equal(result.holds, offline.holds)
    assert result.calibration.description == offline.calibration.description
    # the targets wait for the calibration window: after the rest (5 s) for rest and auto
    window_end = offline.calibration.rest_end_s
    assert raw.t[first] - raw.t[0] >= window_end - 0.05


def test_online_vqf_equals_its_batch_use(raw):
    pytest.importorskip("vqf")
    rec, _ = synthetic_recording(seed=5, config=CONFIG)
    online, _, _ = _follow(raw, method="vqf")
    np.testing.assert_allclose(online.result().targets, imu_targets(rec, method="vqf").targets, atol=1e-9)


def test_uniform_clock_bridges_and_counts_defects():
    clock = UniformClock(50.0, max_bridge_s=1.0)
    g, a = np.zeros(3), np.array([0.0, 0.0, 9.81])
    t = list(np.arange(0, 1, 0.02))
    n = 0
    for i, ti in enumerate(t):
        if i == 10:
            n += len(clock.push(ti, [np.nan, 0, 0], a))  # a NaN sample: skipped, bridged
            continue
        n += len(clock.push(ti, g + ti, a))
        if i == 20:
            clock.push(ti - 0.01, g, a)  # out of order
            clock.push(ti, g, a)  # repeated
    n += len(clock.push(1.5, g, a))  # a gap of 0.52 s: bridged (longer than a file allows)
    c = clock.counts
    assert (c.nan, c.out_of_order, c.repeated, c.gaps, c.long_gaps) == (1, 1, 1, 1, 1)
    assert n == 76 and abs(c.longest_gap_s - 0.52) < 1e-9
    assert any("out of order" in note for note in c.notes()) and any("longer than" in note for note in c.notes())
    with pytest.raises(StreamStop, match="jump"):
        clock.push(10.0, g, a)


def test_target_map_equals_the_array_mapping():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    kwargs = dict(radius=0.3, azimuth_offset=0.5, azimuth_gain=1.5, elevation_gain=0.7, forearm_axis=(0, 1, 0.2))
    mapped = TargetMap(q[0], **kwargs)
    np.testing.assert_allclose(np.array([mapped(x) for x in q]), orientation_to_targets(q, q[0], **kwargs), atol=1e-12)


def test_hold_counter_counts_the_offline_holds():
    rec, truth = synthetic_recording(seed=5, config=CONFIG)
    counter = HoldCounter(rec.rate_hz, after_s=truth.rest[1])
    for t, g in zip(rec.t, rec.gyr):
        counter.update(t, g)
    offline = detect_holds(rec.t, rec.gyr)
    # the last hold runs to the end of the recording and is not finished for the counter
    assert counter.holds == len(offline[offline[:, 0] >= truth.rest[1]]) - 1 >= 2


def test_calibration_waits_and_fails_in_one_line():
    online = OnlineTargets(50.0, calibration="rest")
    for k in range(100):  # 2 s of an arm swinging back and forth: never still
        assert online.push(k / 50, np.array([0.5 * np.sin(k / 5), 0.0, 0.0]), np.array([0.0, 0.0, 9.81])) == []
    assert not online.calibrated
    with pytest.raises(ImuFormatError, match="no rest period"):
        online.flush()
    with pytest.raises(ImuFormatError, match="a replay needs at least"):
        OnlineTargets(50.0).result()


def test_channel_layouts():
    labels = [Channel(f"quat_{c}") for c in "wxyz"] + [Channel(f"gyro_{a}", "deg/s") for a in "xyz"] + [Channel(f"acc_{a}", "g") for a in "xyz"]
    layout = layout_from_channels("lsl:arm", 10, labels)
    assert (layout.gyro, layout.acc, layout.quat, layout.hints) == ((4, 5, 6), (7, 8, 9), (0, 1, 2, 3), {"g": "deg/s", "a": "g"})
    typed = [Channel(a.upper(), "rad/s", "Gyroscope") for a in "xyz"] + [Channel(a.upper(), "m/s^2", "Accelerometer") for a in "xyz"]
    assert layout_from_channels("lsl:arm", 6, typed).hints == {"g": "rad/s", "a": "m/s2"}
    roles = parse_stream_columns("t,ax,ay,az,gx,gy,gz")
    assert layout_from_channels("lsl:arm", 7, [], roles).gyro == (4, 5, 6)
    problems = {
        "not an IMU stream": (4, [Channel(n) for n in ("Fp1", "Fp2", "C3", "C4")], None),
        "without channel labels": (6, [], None),
        "missing channel(s) ax, ay, az": (3, [Channel(f"gyro_{a}") for a in "xyz"], None),
        "names 7": (6, [], roles),
    }
    for phrase, (count, channels, columns) in problems.items():
        with pytest.raises(ImuFormatError, match=re.escape(phrase)) as err:
            layout_from_channels("lsl:arm", count, channels, columns, "EEG")
        assert "\n" not in str(err.value) and str(err.value).startswith("lsl:arm: ")
    for bad in ("gx,gy,gz,ax,ay", "gx,gy,gz,ax,ay,az,qw", "gx,gy,gz,ax,ay,az,zz"):
        with pytest.raises(ValueError):
            parse_stream_columns(bad)


def test_lsl_sources():
    assert (parse_source("lsl:arm").prop, parse_source("lsl:arm").value) == ("name", "arm")
    assert (parse_source("lsl:type=IMU").prop, str(parse_source("lsl:type=IMU"))) == ("type", "lsl:type=IMU")
    assert parse_source("arm.csv") is None
    for bad in ("lsl:", "lsl:colour=red"):
        with pytest.raises(ValueError):
            parse_source(bad)
