"""No input ends in a traceback: valid recordings corrupted at random give a result or one ImuFormatError.

The corruptions are the ones real files meet: flipped bytes, cut and shuffled lines, emptied
cells, NaN and inf, a byte-order mark, CRLF, another delimiter, a file cut to a few lines,
binary junk. Each case runs the reader and the whole target pipeline (calibration, fusion,
mapping, trials) in-process; the SAN replay runs for a few (the CLI tests run others).
"""

import importlib.util
import time

import numpy as np
import pytest

from snntd3_jax.imu import ImuFormatError, imu_targets, load_recording, replay
from snntd3_jax.imu.mapping import in_workspace

from tests.helpers import DATA
SOURCES = [DATA / "myo_spec_2s.csv", DATA / "myo_raw_log.csv", DATA / "myo_pyomyo_semicolon.csv"]
CASES = 300


def corrupt(data: bytes, rng) -> bytes:
    """One random corruption (or two) of a file's bytes."""
    kind = rng.integers(12)
    lines = data.splitlines(keepends=True)
    if kind == 0:  # flip bytes
        b = bytearray(data)
        for i in rng.integers(0, len(b), size=rng.integers(1, 20)):
            b[i] = rng.integers(256)
        return bytes(b)
    if kind == 1:  # cut lines (mid-line)
        for _ in range(rng.integers(1, 5)):
            i = rng.integers(len(lines))
            lines[i] = lines[i][: rng.integers(len(lines[i]) + 1)]
        return b"".join(lines)
    if kind == 2:  # shuffle some lines
        idx = np.arange(len(lines))
        sub = rng.choice(idx, size=min(len(idx), rng.integers(2, 30)), replace=False)
        idx[np.sort(sub)] = sub
        return b"".join(lines[i] for i in idx)
    if kind == 3:  # empty cells
        out = []
        for line in lines:
            if rng.random() < 0.1:
                sep = b";" if b";" in line else b","
                cells = line.split(sep)
                cells[rng.integers(len(cells))] = b""
                line = sep.join(cells)
            out.append(line)
        return b"".join(out)
    if kind == 4:  # NaN / inf
        out = []
        for line in lines:
            if rng.random() < 0.05:
                sep = b";" if b";" in line else b","
                cells = line.split(sep)
                cells[rng.integers(len(cells))] = rng.choice([b"nan", b"inf", b"-inf", b"NaN"])
                line = sep.join(cells)
            out.append(line)
        return b"".join(out)
    if kind == 5:  # byte-order mark
        return b"\xef\xbb\xbf" + data
    if kind == 6:  # CRLF
        return data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
    if kind == 7:  # another delimiter
        return data.replace(b",", rng.choice([b";", b"\t", b" "]))
    if kind == 8:  # truncated to a few lines
        return b"".join(lines[: rng.integers(1, 5)])
    if kind == 9:  # binary junk, whole or appended
        junk = rng.integers(0, 256, size=rng.integers(1, 400)).astype(np.uint8).tobytes()
        return junk if rng.random() < 0.5 else data + junk
    if kind == 10:  # lines dropped (gaps)
        keep = [line for line in lines if rng.random() > 0.15]
        return b"".join(keep)
    return corrupt(corrupt(data, rng), rng)  # two at once


def run_case(path):
    """'ok' or 'error'; anything else (another exception) fails the test."""
    try:
        rec = load_recording(path)
        stream = imu_targets(rec)
    except ImuFormatError as err:
        message = str(err)
        assert "\n" not in message and message.startswith(str(path)), message
        return "error", None
    assert np.all(np.isfinite(stream.targets)) and np.all(in_workspace(stream.targets))
    assert len(stream.holds) >= 1
    return "ok", stream


def test_corrupted_recordings_end_in_a_result_or_one_error(tmp_path):
    rng = np.random.default_rng(2024)
    sources = [p.read_bytes() for p in SOURCES]
    outcomes = {"ok": 0, "error": 0}
    kept = []
    tic = time.perf_counter()
    for case in range(CASES):
        path = tmp_path / f"case{case}.csv"
        path.write_bytes(corrupt(sources[case % len(sources)], rng))
        outcome, stream = run_case(path)
        outcomes[outcome] += 1
        if stream is not None and len(kept) < 3:
            kept.append(stream)
    elapsed = time.perf_counter() - tic
    # both outcomes occur: the corruptions neither all break nor all pass unnoticed
    assert outcomes["ok"] > 30 and outcomes["error"] > 30, outcomes
    assert elapsed < 60.0, elapsed
    # a few survivors through the full replay (a trivial policy: the replay, not the SAN, is tested)
    for stream in kept:
        result = replay(lambda obs: np.zeros(3), stream.t, stream.targets, stream.holds)
        assert result.trials >= 1 and np.isfinite(result.tracking_error_mm_median)


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x02\x03" * 10, b"\xff\xfe" + "t,gx\n".encode("utf-16-le"), b"\x89HDF\r\n\x1a\n"])
def test_odd_bytes(tmp_path, data):
    path = tmp_path / "odd.csv"
    path.write_bytes(data)
    assert run_case(path)[0] == "error"


def test_corrupted_myo_capture_sets_and_hdf5_files(tmp_path):
    """The per-sensor Myo Data Capture set (one file damaged) and the BROAD excerpt (bytes damaged)."""
    import shutil

    rng = np.random.default_rng(99)
    outcomes = {"ok": 0, "error": 0}
    for case in range(45):
        folder = tmp_path / f"set{case}"
        shutil.copytree(DATA / "myo_capture", folder)
        victim = sorted(folder.iterdir())[case % 3]
        victim.write_bytes(corrupt(victim.read_bytes(), rng))
        outcomes[run_case(folder)[0]] += 1
    assert outcomes["ok"] > 5 and outcomes["error"] > 5, outcomes
    if importlib.util.find_spec("h5py") is None:
        return
    original = (DATA / "broad_03_excerpt_50hz.h5").read_bytes()
    outcomes = {"ok": 0, "error": 0}
    for case in range(24):
        data = bytearray(original)
        if case % 2:
            data = data[: rng.integers(8, len(data))]
        else:
            for i in rng.integers(0, len(data) if case % 4 else 4096, size=rng.integers(1, 40)):
                data[i] = rng.integers(256)
        path = tmp_path / f"trial{case}.h5"
        path.write_bytes(bytes(data))
        outcomes[run_case(path)[0]] += 1
    assert outcomes["error"] > 5, outcomes
