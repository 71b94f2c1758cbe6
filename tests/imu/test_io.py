"""Readers: Myo CSV, SI CSV and BROAD HDF5, resampling, and every malformed-file case.

A bad file must give one ``ImuFormatError`` whose message is one line naming the file and
the problem, or be bridged explicitly with a warning in the recording.
"""

import math

import numpy as np
import pytest

from snntd3_jax.imu import ImuFormatError, load_recording, write_myo_csv, write_si_csv
from snntd3_jax.imu.io import MYO_COLUMNS, CsvOptions, detect_format
from snntd3_jax.imu.recording import GRAVITY, from_samples
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream

from tests.helpers import DATA
BROAD_EXCERPT = DATA / "broad_03_excerpt_50hz.h5"


@pytest.fixture(scope="module")
def raw():
    stream, _, _ = synthetic_stream(3, SyntheticConfig(n_holds=2, rest_s=3.0))
    return stream


@pytest.fixture
def myo_lines(raw, tmp_path):
    """The lines of a valid Myo CSV (header first)."""
    path = write_myo_csv(tmp_path / "good.csv", raw.t, raw.gyr, raw.acc, raw.quat)
    return path.read_text().splitlines()


def write(tmp_path, lines, name="bad.csv"):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def set_field(line, column, value):
    cells = line.split(",")
    cells[MYO_COLUMNS.index(column)] = value
    return ",".join(cells)


def field(line, column):
    return line.split(",")[MYO_COLUMNS.index(column)]


def assert_one_line_error(path, *phrases, fmt="auto", options=CsvOptions()):
    with pytest.raises(ImuFormatError) as info:
        load_recording(path, fmt=fmt, options=options)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    for phrase in phrases:
        assert phrase in message, message
    return message


# -- good files ------------------------------------------------------------------------------
def test_myo_csv_units_and_uniform_clock(raw, tmp_path):
    path = write_myo_csv(tmp_path / "arm.csv", raw.t, raw.gyr, raw.acc, raw.quat)
    assert detect_format(path) == "myo"
    rec = load_recording(path)
    assert rec.fmt == "myo" and rec.rate_hz == 50.0 and rec.warnings == ()
    # uniform clock although the file's timestamps are jittered
    assert np.ptp(np.diff(np.round(raw.t * 1e6))) > 1000  # jitter of more than 1 ms in the file
    np.testing.assert_allclose(np.diff(rec.t), 0.02, atol=1e-12)
    # deg/s -> rad/s and g -> m/s^2, interpolated at the uniform times
    expect = from_samples(raw.t, raw.gyr, raw.acc, source="x", fmt="x", rate_hz=50.0)
    np.testing.assert_allclose(rec.gyr, expect.gyr, atol=np.deg2rad(1 / 16))
    np.testing.assert_allclose(rec.acc, expect.acc, atol=GRAVITY / 2048)
    assert np.median(np.linalg.norm(rec.acc, axis=1)) == pytest.approx(GRAVITY, rel=0.01)


def test_myo_csv_exact_conversion(tmp_path):
    lines = [",".join(MYO_COLUMNS)]
    for i in range(3):
        lines.append(f"{i},{1_000_000 + 20_000 * i},0,0,0,1,90.0,-45.0,0.0625,0,0,1.0")
    rec = load_recording(write(tmp_path, lines))
    np.testing.assert_allclose(rec.t, [0.0, 0.02, 0.04])
    assert rec.t_start_s == pytest.approx(1.0)
    np.testing.assert_allclose(rec.gyr[0], [math.pi / 2, -math.pi / 4, math.radians(0.0625)])
    np.testing.assert_allclose(rec.acc[0], [0.0, 0.0, GRAVITY])
    np.testing.assert_allclose(rec.quat[0], [1.0, 0.0, 0.0, 0.0])  # x,y,z,w columns -> w,x,y,z


def test_si_csv_round_trip_with_quaternion(raw, tmp_path):
    path = write_si_csv(tmp_path / "si.csv", raw.t, raw.gyr, raw.acc, raw.quat)
    assert detect_format(path) == "si"
    rec = load_recording(path)
    direct = from_samples(raw.t, raw.gyr, raw.acc, raw.quat, source="x", fmt="si")
    np.testing.assert_allclose(rec.gyr, direct.gyr, atol=1e-8)
    np.testing.assert_allclose(rec.acc, direct.acc, atol=1e-7)
    assert rec.quat.shape == (rec.n, 4)


def test_si_csv_columns_in_any_order(tmp_path):
    lines = ["acc_z,acc_y,acc_x,gyr_z,gyr_y,gyr_x,t"] + [f"9.81,0,0,0.3,0.2,0.1,{0.01 * i}" for i in range(5)]
    rec = load_recording(write(tmp_path, lines), fmt="si")
    np.testing.assert_allclose(rec.gyr[0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rec.acc[0], [0.0, 0.0, 9.81])
    assert rec.rate_hz == pytest.approx(100.0)


def test_broad_excerpt_reads():
    pytest.importorskip("h5py")
    rec = load_recording(BROAD_EXCERPT)
    assert rec.fmt == "broad" and rec.rate_hz == 50.0 and rec.n == 3500
    assert rec.quat.shape == (3500, 4) and rec.movement.dtype == bool and 0 < rec.movement.sum() < rec.n
    assert np.median(np.linalg.norm(rec.acc, axis=1)) == pytest.approx(9.81, rel=0.02)


# -- malformed files: one-line errors --------------------------------------------------------
def test_missing_file(tmp_path):
    assert_one_line_error(tmp_path / "nope.csv", "no such file")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_bytes(b"")
    assert_one_line_error(path, "file is empty")
    path.write_text("\n  \n")
    assert_one_line_error(path, "file is empty")


def test_header_only(myo_lines, tmp_path):
    assert_one_line_error(write(tmp_path, myo_lines[:1]), "header only")


def test_unrecognised_header(tmp_path):
    assert_one_line_error(write(tmp_path, ["time,wx,wy,wz", "0,1,2,3"]), "unrecognised CSV header")


def test_missing_columns(myo_lines, tmp_path):
    header = myo_lines[0].replace(",gyroscope_z", "")
    body = [
        ",".join(c for i, c in enumerate(line.split(",")) if i != MYO_COLUMNS.index("gyroscope_z"))
        for line in myo_lines[1:]
    ]
    assert_one_line_error(write(tmp_path, [header] + body), "missing column", "gyroscope_z")
    si = ["t,gyr_x,gyr_y,gyr_z,acc_x,acc_y", "0,0,0,0,0,9.81"]
    assert_one_line_error(write(tmp_path, si, "si.csv"), "missing column", "acc_z")


def test_text_in_numeric_field(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines[5] = set_field(lines[5], "gyroscope_x", "abc")
    assert_one_line_error(write(tmp_path, lines), "data row 5", "gyroscope_x", "'abc' is not a number")


def test_row_with_wrong_field_count(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines[3] = lines[3] + ",7"
    assert_one_line_error(write(tmp_path, lines), "data row 3 has 13 fields")


def test_backwards_timestamps(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines[10] = set_field(lines[10], "timestamp", str(int(field(lines[10], "timestamp")) - 50_000))
    assert_one_line_error(write(tmp_path, lines), "timestamps go backwards", "data row 10")


def test_long_gap(myo_lines, tmp_path):
    lines = myo_lines[:100] + myo_lines[130:]  # 30 samples, 0.6 s, missing
    assert_one_line_error(write(tmp_path, lines), "gap of 0.6", "limit 0.25 s")


def test_long_nan_run(myo_lines, tmp_path):
    lines = list(myo_lines)
    for i in range(50, 70):
        lines[i] = set_field(lines[i], "acceleration_y", "nan")
    assert_one_line_error(write(tmp_path, lines), "no valid gyroscope/accelerometer values for 0.4")


def test_long_saturation(myo_lines, tmp_path):
    lines = list(myo_lines)
    for i in range(200, 215):  # 0.3 s at the Myo's 2000 deg/s full scale
        lines[i] = set_field(lines[i], "gyroscope_y", "2000.0")
    assert_one_line_error(write(tmp_path, lines), "gyroscope saturated", "for 0.3")


def test_flat_topped_accelerometer_without_known_range(tmp_path):
    n = 200
    t = np.arange(n) * 0.01
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    acc[50:70, 0] = 39.2  # clipped at 4 g for 0.2 s
    path = write_si_csv(tmp_path / "si.csv", t, np.zeros((n, 3)), acc)
    assert_one_line_error(path, "accelerometer saturated", "flat at its extreme value")


def test_units_are_detected_reported_and_can_be_forced(tmp_path):
    n = 100
    t = np.arange(n) * 0.02
    in_g = write_si_csv(tmp_path / "g.csv", t, np.zeros((n, 3)), np.tile([0.0, 0.0, 1.0], (n, 1)))
    rec = load_recording(in_g)
    np.testing.assert_allclose(rec.acc[:, 2], GRAVITY)
    assert "accelerometer g (detected, median |a| 1)" in rec.layout
    assert_one_line_error(in_g, "median accelerometer magnitude is 1", "wrong units", options=CsvOptions(acc_unit="m/s2"))
    gyr = np.zeros((n, 3))
    gyr[40:60, 2] = 120.0  # deg/s written where rad/s belong
    in_deg = write_si_csv(tmp_path / "deg.csv", t, gyr, np.tile([0.0, 0.0, 9.81], (n, 1)))
    rec = load_recording(in_deg)
    assert np.max(rec.gyr[:, 2]) == pytest.approx(np.deg2rad(120.0))
    assert "gyroscope deg/s (detected, peak 120 too fast for rad/s)" in rec.layout
    assert_one_line_error(in_deg, "gyroscope reaches 120 rad/s", "wrong units", options=CsvOptions(gyro_unit="rad/s"))


def test_timestamps_in_another_unit(myo_lines, tmp_path):
    lines = [myo_lines[0]] + [
        set_field(line, "timestamp", str(int(field(line, "timestamp")) // 1000)) for line in myo_lines[1:]
    ]  # milliseconds where the Myo CSV has microseconds
    path = write(tmp_path, lines)
    rec = load_recording(path)
    assert rec.rate_hz == 50.0 and "time ms (detected, 50 Hz)" in rec.layout
    assert_one_line_error(path, "sampling rate of 5.002e+04 Hz is implausible", "wrong unit", options=CsvOptions(time_unit="us"))


def test_broad_file_problems(tmp_path):
    h5py = pytest.importorskip("h5py")
    path = tmp_path / "trial.hdf5"
    with h5py.File(path, "w") as f:
        f.create_dataset("imu_gyr", data=np.zeros((10, 3)))
        f.attrs["sampling_rate"] = 100.0
    assert_one_line_error(path, "missing dataset(s): imu_acc")
    with h5py.File(path, "w") as f:
        f.create_dataset("imu_gyr", data=np.zeros((10, 3)))
        f.create_dataset("imu_acc", data=np.zeros((10, 3)))
    assert_one_line_error(path, "missing attribute sampling_rate")
    garbage = tmp_path / "garbage.hdf5"
    garbage.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    assert_one_line_error(garbage, "cannot read HDF5")


def test_unknown_format_name_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="fmt must be one of"):
        load_recording(tmp_path / "x.csv", fmt="xsens")


# -- bridged defects: kept, and reported --------------------------------------------------------
def test_repeated_timestamps_are_dropped_and_reported(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines.insert(20, lines[19])
    lines.insert(40, set_field(lines[39], "gyroscope_x", "5.0"))  # same stamp, different values
    rec = load_recording(write(tmp_path, lines))
    good = load_recording(write(tmp_path, myo_lines, "good.csv"))
    assert rec.n == good.n
    np.testing.assert_allclose(rec.gyr, good.gyr)
    assert any("dropped 2 row(s) with a repeated timestamp" in w for w in rec.warnings)


def test_short_nan_run_is_interpolated_and_reported(myo_lines, tmp_path):
    lines = list(myo_lines)
    for i in range(50, 53):
        lines[i] = set_field(lines[i], "gyroscope_z", "")
    lines[60] = set_field(lines[60], "acceleration_x", "NaN")
    rec = load_recording(write(tmp_path, lines))
    assert np.all(np.isfinite(rec.gyr)) and np.all(np.isfinite(rec.acc))
    assert any("interpolated 2 run(s) of missing values (4 rows" in w for w in rec.warnings)


def test_leading_nan_rows_are_trimmed_and_reported(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines[1] = set_field(lines[1], "gyroscope_x", "nan")
    rec = load_recording(write(tmp_path, lines))
    assert rec.t_start_s == pytest.approx(int(field(myo_lines[2], "timestamp")) * 1e-6)
    assert any("trimmed 1 row(s) without valid values at the start" in w for w in rec.warnings)


def test_short_gap_is_bridged_and_reported(myo_lines, tmp_path):
    rec = load_recording(write(tmp_path, myo_lines[:100] + myo_lines[104:]))  # 4 samples missing
    np.testing.assert_allclose(np.diff(rec.t), 0.02, atol=1e-12)
    assert any("bridged 1 gap(s)" in w for w in rec.warnings)


def test_brief_saturation_is_reported(myo_lines, tmp_path):
    lines = list(myo_lines)
    lines[200] = set_field(lines[200], "acceleration_x", "16.0")
    rec = load_recording(write(tmp_path, lines))
    assert any("accelerometer sample(s) saturated" in w for w in rec.warnings)


def test_from_samples_rejects_a_single_row():
    with pytest.raises(ImuFormatError, match="only 1 data row"):
        from_samples([0.0], [[0, 0, 0]], [[0, 0, 9.81]], source="s", fmt="si")
