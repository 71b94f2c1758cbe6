"""Real-world Myo exports: the usual layouts and units, calibration choices, the device quaternion.

tests/data/make_myo_exports.py wrote one synthetic 2 s stream (no 1 s rest, 3 deg/s gyroscope
noise) in four layouts of common Myo recorders; they must all read to the same samples.
"""

import os

import numpy as np
import pytest

from snntd3_jax.imu import CalibrationError, ImuFormatError, calibrate, imu_targets, load_recording
from snntd3_jax.imu import quaternion as Q
from snntd3_jax.imu.io import CsvOptions
from snntd3_jax.imu.mapping import forearm_angles
from snntd3_jax.imu.recording import GRAVITY

from tests.data import make_myo_exports
from tests.helpers import DATA

EXPORTS = {
    "myo_spec_2s.csv": ("time us", "gyroscope deg/s", "accelerometer g"),
    "myo_capture": ("time us", "gyroscope deg/s", "accelerometer g"),
    "myo_raw_log.csv": ("time s", "gyroscope raw", "accelerometer raw"),
    "myo_pyomyo_semicolon.csv": ("time ms", "gyroscope deg/s", "accelerometer g"),
}


@pytest.fixture(scope="module")
def truth():
    t, gyr, acc, quat = make_myo_exports.stream()
    return t, np.deg2rad(gyr), acc * GRAVITY, quat


@pytest.mark.parametrize("name", list(EXPORTS))
def test_every_export_reads_to_the_same_samples(name, truth):
    rec = load_recording(DATA / name)
    for unit in EXPORTS[name]:
        assert unit in rec.layout, rec.layout
    assert rec.rate_hz == pytest.approx(50.0, rel=0.02) and rec.duration_s == pytest.approx(2.0, abs=0.05)
    t, gyr, acc, quat = truth
    # on the file's own (jittered) clock: interpolate the truth at the uniform times
    at = lambda x: np.stack([np.interp(rec.t, t, x[:, i]) for i in range(x.shape[1])], axis=1)  # noqa: E731
    np.testing.assert_allclose(rec.gyr, at(gyr), atol=np.deg2rad(0.1))
    np.testing.assert_allclose(rec.acc, at(acc), atol=2e-3 * GRAVITY)
    assert Q.angle_between(rec.quat, Q.interpolate(t, quat, rec.t)).max() < np.deg2rad(0.1)


def test_two_second_recording_without_rest_replays_with_auto_calibration():
    rec = load_recording(DATA / "myo_spec_2s.csv")
    with pytest.raises(CalibrationError, match="no rest period of at least 1 s"):
        imu_targets(rec, calibration="rest")
    stream = imu_targets(rec)  # auto
    cal = stream.calibration
    assert cal.mode == "auto:stillest" and cal.description.startswith("calibration: stillest window")
    assert "no rest of 1 s found" in cal.description and cal.gyro_rms_deg_s > 1.0
    # the stillest window lies in the true hold (1.0-2.0 s), and a trial is found there
    assert 1.0 <= cal.rest_start_s and cal.rest_end_s <= 2.0
    assert len(stream.holds) >= 1 and stream.notes  # bridged and said so
    summary = cal.summary()
    assert summary["mode"] == "auto:stillest" and len(summary["window_s"]) == 2 and len(summary["gyro_bias_deg_s"]) == 3


def test_start_and_none_calibrations():
    rec = load_recording(DATA / "myo_spec_2s.csv")
    start = calibrate(rec, mode="start", seconds=0.3)
    assert start.rest_start_s == 0.0 and start.rest_end_s == pytest.approx(0.3, abs=0.021)
    np.testing.assert_allclose(start.gyro_bias, rec.gyr[: int(round(0.3 * rec.rate_hz)) + 1].mean(axis=0), atol=1e-9)
    with pytest.raises(ImuFormatError, match="needs 5 s but the recording lasts 2"):
        calibrate(rec, mode="start", seconds=5.0)
    quat = np.tile(Q.from_rotvec([0.0, 0.3, 0.0]), (rec.n, 1))
    none = calibrate(rec, quat, mode="none")
    assert np.all(none.gyro_bias == 0) and np.allclose(none.reference_quat, quat[0])
    assert imu_targets(rec, calibration="none").calibration.summary()["window_s"] is None


def test_device_orientation_follows_the_true_forearm(truth):
    """The device's own quaternion (in a world frame of its own) gives the true elevation and relative azimuth."""
    rec = load_recording(DATA / "myo_capture")
    stream = imu_targets(rec, method="device", calibration="start:0.3")
    raw, traj, _ = make_myo_exports.synthetic_stream(make_myo_exports.SEED, make_myo_exports.CONFIG)
    q_true = traj(rec.t + raw.t[0])  # the exports start their clock at the first raw sample
    az, el = forearm_angles(stream.quat, stream.calibration.reference_quat)
    az_true, el_true = forearm_angles(q_true, Q.mean(q_true[: 16]))
    assert np.rad2deg(np.max(np.abs(el - el_true))) < 1.0
    assert np.rad2deg(np.max(np.abs(np.angle(np.exp(1j * (az - az_true)))))) < 1.5
    # and the fused estimate agrees with it to a few degrees
    fused = imu_targets(rec, method="kalman", calibration="start:0.3")
    assert np.rad2deg(np.median(np.abs(forearm_angles(fused.quat)[1] - el))) < 3.0


def test_device_orientation_needs_a_quaternion(tmp_path):
    lines = ["t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z"] + [f"{0.02 * i},0,0,0,0,0,9.81" for i in range(60)]
    path = tmp_path / "noquat.csv"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ImuFormatError, match="has no orientation quaternion"):
        imu_targets(load_recording(path), method="device")


def _numbered(tmp_path, order, truth, header=True):
    t, gyr, acc, quat = truth
    q = quat if order == "wxyz" else quat[:, [1, 2, 3, 0]]
    rows = [f"{t[i]:.6f}," + ",".join(f"{v:.6f}" for v in (*q[i], *np.rad2deg(gyr[i]), *(acc[i] / GRAVITY))) for i in range(len(t))]
    head = ["time,quat_1,quat_2,quat_3,quat_4,gyro_1,gyro_2,gyro_3,acc_1,acc_2,acc_3"] if header else []
    path = tmp_path / f"{order}.csv"
    path.write_text("\n".join(head + rows) + "\n")
    return path


@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_quaternion_order_is_detected_from_gravity(tmp_path, truth, order):
    rec = load_recording(_numbered(tmp_path, order, truth))
    shown = "w,x,y,z" if order == "wxyz" else "x,y,z,w"
    assert f"quaternion {shown} order (detected from gravity)" in rec.layout
    assert Q.angle_between(rec.quat, Q.interpolate(truth[0], truth[3], rec.t)).max() < np.deg2rad(0.1)


def test_header_less_file_needs_named_columns(tmp_path, truth):
    path = _numbered(tmp_path, "xyzw", truth, header=False)
    with pytest.raises(ImuFormatError, match="has no header line"):
        load_recording(path)
    roles = ("t", "qx", "qy", "qz", "qw", "gx", "gy", "gz", "ax", "ay", "az")
    rec = load_recording(path, options=CsvOptions(columns=roles))
    assert Q.angle_between(rec.quat, Q.interpolate(truth[0], truth[3], rec.t)).max() < np.deg2rad(0.1)


def test_text_variants_read_alike(tmp_path):
    base = (DATA / "myo_spec_2s.csv").read_bytes()
    good = load_recording(DATA / "myo_spec_2s.csv")
    variants = {
        "bom.csv": b"\xef\xbb\xbf" + base,
        "crlf.csv": base.replace(b"\n", b"\r\n"),
        "semicolon.csv": base.replace(b",", b";"),
        "tab.tsv": base.replace(b",", b"\t"),
        "utf16.csv": base.decode().encode("utf-16"),
        "comment.csv": b"# exported by a recorder\n" + base,
        "cut.csv": base[: base.rindex(b",")],  # the last line cut mid-write
    }
    for name, data in variants.items():
        (tmp_path / name).write_bytes(data)
        rec = load_recording(tmp_path / name)
        n = good.n - 1 if name == "cut.csv" else good.n
        np.testing.assert_allclose(rec.gyr, good.gyr[:n], err_msg=name)
    assert any("cut short" in w for w in rec.warnings)


def test_unusable_paths_are_one_line_errors(tmp_path):
    with pytest.raises(ImuFormatError, match="is a directory with no Myo Data Capture"):
        load_recording(tmp_path)
    junk = tmp_path / "junk.csv"
    junk.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ImuFormatError, match="not a text CSV file: binary byte 0x00 at offset 0"):
        load_recording(junk)
    if os.geteuid() != 0:  # root reads anything
        locked = tmp_path / "locked.csv"
        locked.write_text("t,gyr_x\n")
        locked.chmod(0)
        with pytest.raises(ImuFormatError, match="permission denied"):
            load_recording(locked)


def test_date_time_stamps(tmp_path):
    start = np.datetime64("2019-05-01T12:00:00.000")
    lines = ["time,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z"] + [
        f"{str(start + np.timedelta64(20 * i, 'ms')).replace('T', ' ')},0.5,0,0,0,0,1.0" for i in range(100)
    ]
    path = tmp_path / "clock.csv"
    path.write_text("\n".join(lines) + "\n")
    rec = load_recording(path)
    assert rec.rate_hz == 50.0 and "time s (date-time stamps)" in rec.layout
    assert rec.t_start_s == pytest.approx(float(start.astype("datetime64[s]").astype(np.int64)))
