"""Readers and writers for IMU files: Myo CSV exports in their usual variants, a plain SI CSV, BROAD HDF5.

What common Myo recorders write (docs/imu_formats.md has each with an example):

- the Myo CSV of the common recorders, header ``index,timestamp,orientation_x,orientation_y,orientation_z,
  orientation_w,gyroscope_x,gyroscope_y,gyroscope_z,acceleration_x,acceleration_y,
  acceleration_z``: timestamp in microseconds, gyroscope in deg/s, acceleration in g (the
  units of the Myo SDK's ``onGyroscopeData``/``onAccelerometerData`` callbacks, whose
  ``uint64_t timestamp`` is in microseconds), quaternion x, y, z, w;
- "Myo Data Capture" (the Myo SDK's data-capture sample, hub id
  ``com.undercoveryeti.myo-data-capture``, copied into many projects on GitHub): one file per
  sensor, ``gyro-<time>.csv`` and ``accelerometer-<time>.csv`` with header
  ``timestamp,x,y,z`` and ``orientation-<time>.csv`` with ``timestamp,x,y,z,w``, the same
  SDK units. Pass any one of the files, or their folder: the set is read together;
- logs of the raw BLE stream (dzhu/myo-raw ``myo_raw.py`` and forks such as pyomyo): the
  integers the armband sends, quaternion w, x, y, z first, then accelerometer, then
  gyroscope (headers like ``ori_w,...,accel_1,...,gyro_1`` or ``Quat_w,...,Acc_x,...,Gyro_x``),
  with the raw scales quaternion / 16384, accelerometer / 2048 g, gyroscope / 16 deg/s, and
  timestamps from ``time.time()`` (seconds) or milliseconds.

So a CSV is read by naming its columns, not by their position: time (``timestamp``,
``time``, ``t``, ...), gyroscope (``gyroscope_x``, ``gyro_x``, ``gyr_x``, ``gx``,
``gyro_1``, ...), accelerometer (``acceleration_x``, ``accel_x``, ``acc_x``, ``ax``, ...),
optional quaternion (``orientation_w``, ``quat_w``, ``ori_w``, ``qw``, ``q0``...``q3``
scalar first; ``quat_1``...``quat_4`` are ambiguous, see ``CsvOptions.quat_order``). A unit
in the name (``gyro_x (rad/s)``, ``time_ms``) is used. Otherwise units are detected from the
data and reported in ``Recording.layout``: the time unit (s, ms, us, ns) from the median step
(the rate nearest 50 Hz wins; date-time stamps such as ``2019-05-01 12:00:00.020`` are read too), the accelerometer (m/s^2, g, raw /2048 g) from its median
magnitude (about 9.81, 1 or 2048), the quaternion's raw scale from its norm, the gyroscope
(rad/s, deg/s, raw /16 deg/s) from the device quaternion's rate of turn when the file has one,
else from its peak (above 35 means not rad/s, above 2000 not deg/s), else the format's default
(Myo: deg/s, SI: rad/s). ``CsvOptions`` overrides any of these; a header-less file needs its
columns named there.

Text handling: UTF-8 with or without a byte-order mark, UTF-16 with one, Latin-1 text; LF or
CRLF line ends; ``,``, ``;``, tab, ``|`` or whitespace as delimiter (``;`` or tab files may
use decimal commas); lines starting with ``#`` are comments. Empty fields and ``nan`` are
missing values (bridged if short, see ``recording.from_samples``); a last line cut short
(a recorder stopped mid-write) is dropped and reported; any other malformed line is an error.

Formats (``fmt``): ``"auto"``, ``"myo"`` (any Myo-style CSV, Myo default units), ``"si"``
(header ``t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z[,quat_w,quat_x,quat_y,quat_z]``, t in s,
gyroscope rad/s, accelerometer m/s^2 by default), ``"myo-capture"`` (the per-sensor files
above) and ``"broad"`` (an HDF5 trial of the BROAD dataset, Laidig et al., Data 6(7), 2021:
datasets ``imu_gyr`` rad/s, ``imu_acc`` m/s^2, optional ``opt_quat`` and ``movement``,
attribute ``sampling_rate``; needs h5py).

Every problem raises ``ImuFormatError`` (also named ``RecordingError``): one line,
``<file>: <problem>``.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snntd3_jax.imu import quaternion as quat_ops
from snntd3_jax.imu.recording import GRAVITY, ImuFormatError, Limits, Recording, from_samples

FORMATS = ("auto", "myo", "si", "myo-capture", "broad")

MYO_COLUMNS = (
    "index",
    "timestamp",
    "orientation_x",
    "orientation_y",
    "orientation_z",
    "orientation_w",
    "gyroscope_x",
    "gyroscope_y",
    "gyroscope_z",
    "acceleration_x",
    "acceleration_y",
    "acceleration_z",
)
SI_COLUMNS = ("t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z")
SI_QUAT_COLUMNS = ("quat_w", "quat_x", "quat_y", "quat_z")

# Myo raw scales: the values in a Myo CSV are integers divided by these
MYO_QUAT_SCALE = 16384.0
MYO_ACC_SCALE = 2048.0  # per g
MYO_GYR_SCALE = 16.0  # per deg/s
MYO_GYR_RANGE = np.deg2rad(2000.0)  # rad/s
MYO_ACC_RANGE = 16.0 * GRAVITY  # m/s^2

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
GYRO_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180.0, "raw": math.pi / 180.0 / MYO_GYR_SCALE}
ACC_UNITS = {"m/s2": 1.0, "g": GRAVITY, "raw": GRAVITY / MYO_ACC_SCALE}
QUAT_ORDERS = ("wxyz", "xyzw")
ROLES = ("t", "gx", "gy", "gz", "ax", "ay", "az", "qw", "qx", "qy", "qz", "-")


@dataclass(frozen=True)
class CsvOptions:
    """How to read a CSV where detection is not wanted or not possible; "auto" detects."""

    time_unit: str = "auto"  # one of TIME_UNITS
    gyro_unit: str = "auto"  # one of GYRO_UNITS (raw: Myo integers, 1/16 deg/s)
    acc_unit: str = "auto"  # one of ACC_UNITS (raw: Myo integers, 1/2048 g)
    quat_order: str = "auto"  # wxyz or xyzw, for quaternion columns whose names do not say
    columns: tuple[str, ...] | None = None  # a role per column (ROLES), e.g. for header-less files

    def __post_init__(self):
        for name, value, allowed in (
            ("time_unit", self.time_unit, TIME_UNITS),
            ("gyro_unit", self.gyro_unit, GYRO_UNITS),
            ("acc_unit", self.acc_unit, ACC_UNITS),
            ("quat_order", self.quat_order, QUAT_ORDERS),
        ):
            if value != "auto" and value not in allowed:
                raise ValueError(f"{name} must be auto or one of {', '.join(allowed)}, got {value!r}")
        if self.columns is not None:
            bad = [c for c in self.columns if c not in ROLES]
            if bad:
                raise ValueError(f"unknown column role(s) {', '.join(bad)}: use {','.join(ROLES)}")
            for need in ("t", "gx", "gy", "gz", "ax", "ay", "az"):
                if self.columns.count(need) != 1:
                    raise ValueError(f"columns must name {need} exactly once")


DEFAULT_OPTIONS = CsvOptions()


def parse_columns(text: str) -> tuple[str, ...]:
    """``"t,gx,gy,gz,ax,ay,az"`` -> a tuple of roles (ValueError if one is unknown)."""
    roles = tuple(c.strip().lower() for c in text.split(","))
    CsvOptions(columns=roles)  # validates
    return roles


# -- reading text ------------------------------------------------------------------------
def _read_bytes(path: Path) -> bytes:
    if path.is_dir():
        raise ImuFormatError(path, "is a directory, not a recording file")
    if not path.exists():
        raise ImuFormatError(path, "no such file")
    if not path.is_file():
        raise ImuFormatError(path, "not a regular file")
    try:
        data = path.read_bytes()
    except PermissionError:
        raise ImuFormatError(path, "cannot read the file: permission denied") from None
    except OSError as err:
        raise ImuFormatError(path, f"cannot read the file: {err.strerror or type(err).__name__}") from None
    if not data.strip():
        raise ImuFormatError(path, "file is empty")
    return data


_CONTROL = re.compile(rb"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


def _decode(path: Path, data: bytes, notes: list) -> str:
    """Text of a CSV file: UTF-8 (BOM or not), UTF-16 with a BOM, or Latin-1; binary is refused."""
    if data.startswith(_HDF5_SIGNATURE):
        raise ImuFormatError(path, "is an HDF5 file, not a CSV (use --imu-format broad or auto)")
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError:
            raise ImuFormatError(path, "starts with a UTF-16 byte-order mark but is not valid UTF-16") from None
    control = _CONTROL.search(data)
    if control:
        raise ImuFormatError(
            path,
            f"not a text CSV file: binary byte 0x{data[control.start()]:02x} at offset {control.start()} "
            "(expected a CSV export or a BROAD HDF5 file)",
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        notes.append(f"not UTF-8 (byte 0x{data[err.start]:02x} at offset {err.start}): read as Latin-1")
        return data.decode("latin-1")


_DELIMITERS = (",", ";", "\t", "|")


def _split_lines(path: Path, text: str):
    """(delimiter, rows as lists of stripped cells, first line number of each row)."""
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines())]
    lines = [(n, line) for n, line in lines if line.strip() and not line.lstrip().startswith(("#", "%"))]
    if not lines:
        raise ImuFormatError(path, "file is empty")
    first = lines[0][1]
    counts = {d: first.count(d) for d in _DELIMITERS}
    delimiter = max(counts, key=counts.get)
    if counts[delimiter] == 0:
        delimiter = None if len(first.split()) > 1 else ","
    if delimiter is None:
        rows = [line.split() for _, line in lines]
    else:
        rows = list(csv.reader([line for _, line in lines], delimiter=delimiter))
    rows = [[cell.strip() for cell in row] for row in rows]
    return delimiter, rows, [n for n, _ in lines]


def _number(cell: str, decimal_comma: bool) -> float:
    if cell == "":
        return math.nan
    if decimal_comma:
        cell = cell.replace(",", ".")
    return float(cell)


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace(",", "."))
    except ValueError:
        return False
    return cell != ""


def _clock_time(cell: str) -> float | None:
    """Seconds since 1970 of a date-time stamp ('2019-05-01 12:00:00.020', ISO 8601), or None."""
    if not re.fullmatch(r"\d{4}-\d\d-\d\d[ T]\d\d:\d\d:\d\d(\.\d+)?", cell):
        return None
    try:
        return float(np.datetime64(cell.replace(" ", "T"), "ns").astype(np.int64)) * 1e-9
    except ValueError:
        return None


# -- column names ------------------------------------------------------------------------
_AXIS = {"x": 0, "y": 1, "z": 2, "1": 0, "2": 1, "3": 2}
_TIME_NAMES = {"t", "time", "timestamp", "time_stamp", "ts", "elapsed", "elapsed_time", "sample_time", "seconds"}
_TIME_SUFFIX = {
    "s": "s", "sec": "s", "secs": "s", "seconds": "s", "ms": "ms", "msec": "ms", "millis": "ms",
    "us": "us", "usec": "us", "micros": "us", "microseconds": "us", "ns": "ns", "nsec": "ns",
}  # fmt: skip
_GYRO = re.compile(r"(gyroscope|gyro|gyr|angular_velocity|angvel|g)_?([xyz123])(?:_(.+))?")
_ACC = re.compile(r"(acceleration|accelerometer|accel|acc|linear_acceleration|a)_?([xyz123])(?:_(.+))?")
_QUAT = re.compile(r"(orientation|quaternion|quat|ori|q|rotation|rot)_?([wxyz0-4])")


def _unit_of(text: str, kind: str) -> str | None:
    """A unit named in a header cell ('(deg/s)', '[g]', '_dps', ...), or None."""
    t = text.lower().replace(" ", "").replace("°", "deg").replace("²", "2").replace("^", "")
    t = t.replace("µ", "u").replace("μ", "u")
    if kind == "time":
        return _TIME_SUFFIX.get(t.strip("_"))
    if kind == "gyro":
        if re.search(r"deg|dps", t):
            return "deg/s"
        if re.search(r"rad|rps", t):
            return "rad/s"
        return None
    if kind == "acc":
        if re.search(r"m/?_?s_?2|ms2", t):
            return "m/s2"
        if t.strip("_") in ("g", "gs"):
            return "g"
    return None


def _header_key(cell: str) -> tuple[str, str]:
    """(normalised name, unit text in brackets) of a header cell."""
    name = cell.replace("\ufeff", "").strip().lower()
    unit_text = ""
    m = re.search(r"[\(\[]([^\)\]]*)[\)\]]", name)
    if m:
        unit_text, name = m.group(1), (name[: m.start()] + name[m.end() :])
    return re.sub(r"[^a-z0-9]+", "_", name).strip("_"), unit_text


def _roles_from_header(header):
    """Per column (role or None, unit hint or None), from the header's names."""
    keys = [_header_key(cell) for cell in header]
    # numbered quaternion columns: q0..q3 is scalar first; 1..4 leaves the order open ("q1".."q4")
    zero_based = any((m := _QUAT.fullmatch(k)) and m.group(2) == "0" for k, _ in keys)
    out = []
    for key, unit_text in keys:
        role = hint = None
        if key in _TIME_NAMES:
            role, hint = "t", _unit_of(unit_text, "time")
        elif (m := re.fullmatch(r"(t|time|timestamp|ts)_([a-z]+)", key)) and m.group(2) in _TIME_SUFFIX:
            role, hint = "t", _TIME_SUFFIX[m.group(2)]
        elif m := _GYRO.fullmatch(key):
            role, hint = "g" + "xyz"[_AXIS[m.group(2)]], _unit_of(unit_text or (m.group(3) or ""), "gyro")
        elif m := _ACC.fullmatch(key):
            role, hint = "a" + "xyz"[_AXIS[m.group(2)]], _unit_of(unit_text or (m.group(3) or ""), "acc")
        elif m := _QUAT.fullmatch(key):
            c = m.group(2)
            if c in "wxyz":
                role = "q" + c
            elif zero_based:
                role = "q" + "wxyz"[int(c)] if c != "4" else None
            else:
                role = "q" + c
        out.append((role, hint))
    return out


# -- units -------------------------------------------------------------------------------
def _nearest(value: float, candidates: dict, tolerance: float = 2.0):
    """Name of the candidate scale nearest to ``value`` in ratio, if within ``tolerance``x."""
    if not (np.isfinite(value) and value > 0):
        return None
    name = min(candidates, key=lambda k: abs(math.log(value / candidates[k])))
    return name if abs(math.log(value / candidates[name])) < math.log(tolerance) else None


def _time_unit(t) -> tuple[str | None, str]:
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    if len(dt) == 0:
        return None, ""
    step = float(np.median(dt))
    plausible = {u: 1.0 / (step * f) for u, f in TIME_UNITS.items() if 1.0 <= 1.0 / (step * f) <= 10_000.0}
    if not plausible:
        return None, ""
    unit = min(plausible, key=lambda u: abs(math.log(plausible[u] / 50.0)))
    return unit, f"{plausible[unit]:.3g} Hz"


def _turn_rates(t_s, quat):
    """|angular rate| (N-1,) in rad/s between consecutive (finite) device quaternions."""
    q = quat_ops.normalize(quat)
    rel = quat_ops.multiply(quat_ops.conjugate(q[:-1]), q[1:])
    dt = np.diff(t_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.linalg.norm(quat_ops.to_rotvec(rel), axis=1) / dt


def _order_quat(quat, order):
    return quat if order == "wxyz" else quat[:, [3, 0, 1, 2]]


def _quat_order_from_gravity(quat, acc):
    """"wxyz" or "xyzw": the order under which the accelerometer, turned into the device's
    world frame, stays put (gravity is fixed there, whatever that frame is); None if unclear."""
    ok = np.all(np.isfinite(quat), axis=1) & np.all(np.isfinite(acc), axis=1)
    if ok.sum() < 10:
        return None
    spread = {}
    for order in QUAT_ORDERS:
        q = quat_ops.normalize(_order_quat(quat[ok], order))
        world = quat_ops.rotate(q, acc[ok])
        world = world / np.maximum(np.linalg.norm(world, axis=1, keepdims=True), 1e-12)
        spread[order] = float(np.mean(np.linalg.norm(world - world.mean(axis=0), axis=1)))
    best, other = sorted(spread, key=spread.get)
    return best if spread[best] < 0.5 * spread[other] else None


@dataclass(frozen=True)
class Units:
    """The units chosen for a table's columns (names from TIME_UNITS, GYRO_UNITS, ACC_UNITS)."""

    time: str
    gyro: str
    acc: str
    quat_order: str = "wxyz"  # of the quaternion columns, if any
    quat_raw: bool = False  # quaternion in Myo integers (1/16384)
    text: str = ""  # one line: "units: time s (header), gyroscope ..."

    def apply(self, t, gyr, acc, quat=None):
        """(t s, gyr rad/s, acc m/s^2, quat w, x, y, z or None) of values in these units (arrays (N,), (N, 3), (N, 4))."""
        if quat is not None:
            quat = np.asarray(quat, dtype=float)
            quat = _order_quat(quat / MYO_QUAT_SCALE if self.quat_raw else quat, self.quat_order)
        return (np.asarray(t, dtype=float) * TIME_UNITS[self.time], np.asarray(gyr, dtype=float) * GYRO_UNITS[self.gyro],
                np.asarray(acc, dtype=float) * ACC_UNITS[self.acc], quat)  # fmt: skip


def choose_units(cols, hints, options: CsvOptions, default: dict, quat_named: bool) -> Units:
    """The units of a table's columns: from ``options``, else the header's ``hints``, else
    detected from the data, else ``default`` (see the module docstring); ``cols`` has "t",
    "g", "a" and optionally "q" (columns as read), ``quat_named``: the header names the
    quaternion's order."""
    t, gyr, acc, quat = cols["t"], cols["g"], cols["a"], cols.get("q")
    said = []

    def pick(option, hint, detect, fallback):
        if option != "auto":
            return option, "option"
        if hint is not None:
            return hint, "header"
        unit, how = detect()
        if unit is not None:
            return unit, f"detected, {how}" if how else "detected"
        return fallback, f"assumed, {default['name']} default"

    t_unit, how = pick(options.time_unit, hints.get("t"), lambda: _time_unit(t), default["t"])
    if hints.get("t_how") and options.time_unit == "auto":
        how = hints["t_how"]
    said.append(f"time {t_unit} ({how})")
    t_s = t * TIME_UNITS[t_unit]

    def acc_detect():
        norm = float(np.nanmedian(np.linalg.norm(acc, axis=1))) if np.any(np.isfinite(acc)) else math.nan
        unit = _nearest(norm, {"m/s2": GRAVITY, "g": 1.0, "raw": MYO_ACC_SCALE})
        return unit, f"median |a| {norm:.4g}" if unit else ""

    acc_unit, acc_how = pick(options.acc_unit, hints.get("a"), acc_detect, default["a"])
    acc_si = acc * ACC_UNITS[acc_unit]

    order, raw_quat = "wxyz", False
    if quat is not None:
        finite = np.all(np.isfinite(quat), axis=1)
        norm = float(np.median(np.linalg.norm(quat[finite], axis=1))) if finite.any() else math.nan
        raw_quat = _nearest(norm, {"unit": 1.0, "raw": MYO_QUAT_SCALE}) == "raw"
        if raw_quat:
            quat = quat / MYO_QUAT_SCALE
        if quat_named:
            order, q_how = "wxyz", "header"
        elif options.quat_order != "auto":
            order, q_how = options.quat_order, "option"
        else:
            found = _quat_order_from_gravity(quat, acc_si)
            order, q_how = (found, "detected from gravity") if found else ("wxyz", "assumed")
        quat = _order_quat(quat, order)
        q_text = f"quaternion {'w,x,y,z' if order == 'wxyz' else 'x,y,z,w'} order ({q_how})"
        if raw_quat:
            q_text += ", raw /16384"

    def gyro_detect():
        mag = np.linalg.norm(gyr, axis=1)
        if quat is not None:
            rates = _turn_rates(t_s, quat)
            moving = np.isfinite(rates) & (rates > 0.2) & np.isfinite(mag[1:])
            if moving.sum() >= 10:
                ratio = float(np.median(mag[1:][moving]) / np.median(rates[moving]))
                unit = _nearest(1.0 / ratio, GYRO_UNITS, tolerance=1.6)
                if unit:
                    return unit, "matches the device quaternion's turn rate"
        peak = float(np.nanmax(np.abs(gyr))) if np.any(np.isfinite(gyr)) else 0.0
        if peak > 2000.0 * 1.01:
            return "raw", f"peak {peak:.4g} above 2000 deg/s"
        if peak > 35.0 and default["g"] == "rad/s":
            return "deg/s", f"peak {peak:.4g} too fast for rad/s"
        return None, ""

    gyro_unit, gyro_how = pick(options.gyro_unit, hints.get("g"), gyro_detect, default["g"])
    said += [f"gyroscope {gyro_unit} ({gyro_how})", f"accelerometer {acc_unit} ({acc_how})"]
    if quat is not None:
        said.append(q_text)
    return Units(t_unit, gyro_unit, acc_unit, order, raw_quat, "units: " + ", ".join(said))


def _convert_units(path, cols, hints, options: CsvOptions, default: dict, quat_named: bool):
    """(t s, gyr rad/s, acc m/s^2, quat w,x,y,z or None, one-line report)."""
    units = choose_units(cols, hints, options, default, quat_named)
    return (*units.apply(cols["t"], cols["g"], cols["a"], cols.get("q")), units.text)


_DEFAULTS = {
    "myo": {"name": "Myo", "t": "us", "g": "deg/s", "a": "g"},
    "si": {"name": "SI", "t": "s", "g": "rad/s", "a": "m/s2"},
}


# -- the table reader --------------------------------------------------------------------
def _table(path: Path, options: CsvOptions, notes: list):
    """(columns by role as float arrays, unit hints by sensor, whether the quaternion's
    order is named by the header, header cells or None)."""
    text = _decode(path, _read_bytes(path), notes)
    delimiter, rows, line_no = _split_lines(path, text)
    first = rows[0]
    headerless = all(_is_number(c) for c in first if c) and any(first)
    if options.columns is not None:
        roles = [(r if r != "-" else None, None) for r in options.columns]
        header = None if headerless else first
        data, data_lines = (rows, line_no) if headerless else (rows[1:], line_no[1:])
        width = len(roles)
    elif headerless:
        raise ImuFormatError(
            path,
            "has no header line: name its columns with --imu-columns (e.g. t,qw,qx,qy,qz,ax,ay,az,gx,gy,gz)",
        )
    else:
        header = first
        while header and header[-1] == "":
            header = header[:-1]  # a trailing delimiter
        roles = _roles_from_header(header)
        data, data_lines = rows[1:], line_no[1:]
        width = len(header)
        _check_header(path, header, roles)
    if not data:
        raise ImuFormatError(path, "header only, no data rows")
    decimal_comma = delimiter in (";", "\t", None) and any(
        re.fullmatch(r"-?\d+,\d+", c) for row in data[:50] for c in row
    )
    if decimal_comma:
        notes.append("decimal commas read as decimal points")
    index = {}
    for c, (role, _) in enumerate(roles):
        if role is not None and role not in index:
            index[role] = c
    keys = list(index)
    values, clock_times = _parse_rows(path, data, data_lines, width, index, header, decimal_comma, notes)
    if len(values) == 0:
        raise ImuFormatError(path, "header only, no data rows")
    cols = {role: values[:, j] for j, role in enumerate(keys)}
    hints = {"t": "s", "t_how": "date-time stamps"} if clock_times else {}
    for role, hint in roles:
        if role and hint:
            hints.setdefault(role[0] if role != "t" else "t", hint)
    named_quat = header is not None and options.columns is None and all(
        r in index for r in ("qw", "qx", "qy", "qz")
    )
    out = {"t": cols["t"], "g": np.stack([cols[f"g{a}"] for a in "xyz"], axis=1),
           "a": np.stack([cols[f"a{a}"] for a in "xyz"], axis=1)}  # fmt: skip
    if all(f"q{c}" in cols for c in "wxyz"):
        out["q"] = np.stack([cols[f"q{c}"] for c in "wxyz"], axis=1)
    elif all(f"q{c}" in cols for c in "1234"):
        out["q"] = np.stack([cols[f"q{c}"] for c in "1234"], axis=1)  # order decided later
    return out, hints, named_quat, header


def _parse_rows(path, data, data_lines, width, index, header, decimal_comma, notes):
    """(values as rows by column role in ``index``'s order, whether the time column held clock
    stamps); a last row cut short is dropped with a note, any other row of the wrong width or
    with a cell that is not a number is an ImuFormatError naming its line."""
    keys = list(index)
    values = np.full((len(data), len(keys)), np.nan)
    clock_times = False
    keep = np.ones(len(data), dtype=bool)
    for r, row in enumerate(data):
        while len(row) > width and row[-1] == "":
            row = row[:-1]
        if len(row) != width:
            if r == len(data) - 1 and len(row) < width:
                keep[r] = False
                notes.append(f"dropped the last line (line {data_lines[r]}), cut short: {len(row)} of {width} fields")
                continue
            raise ImuFormatError(
                path, f"data row {r + 1} has {len(row)} fields, the header has {width} (line {data_lines[r]})"
            )
        for j, role in enumerate(keys):
            cell = row[index[role]]
            try:
                values[r, j] = _number(cell, decimal_comma)
            except ValueError:
                if role == "t" and (stamp := _clock_time(cell)) is not None:
                    values[r, j] = stamp
                    clock_times = True
                    continue
                shown = cell if len(cell) <= 20 else cell[:17] + "..."
                name = header[index[role]] if header and index[role] < len(header) else role
                raise ImuFormatError(path, f"data row {r + 1}, column {name}: {shown!r} is not a number") from None
    return values[keep], clock_times


def _check_header(path, header, roles):
    found = {r for r, _ in roles if r}
    shown = ",".join(header)[:80]
    if "t" not in found and not any(r and r[0] in "ga" for r, _ in roles):
        raise ImuFormatError(
            path,
            f"unrecognised CSV header '{shown}': expected Myo (timestamp,gyroscope_x,...), SI (t,gyr_x,...) "
            "or similar columns, or name them with --imu-columns",
        )
    if not any(r and r[0] in "ga" for r, _ in roles):
        raise ImuFormatError(
            path,
            f"unrecognised CSV header '{shown}': no gyroscope or accelerometer columns (gyroscope_x, acc_x, ...)",
        )
    missing = []

    def prefix_of(kind):
        for cell, (r, _) in zip(header, roles):
            if r and r[0] == kind:
                return cell.strip().lower()[:-1]
        return None

    if "t" not in found:
        missing.append("timestamp")
    for kind, canonical in (("g", "gyroscope_"), ("a", "acceleration_")):
        prefix = prefix_of(kind) or canonical
        missing += [prefix + a for a in "xyz" if f"{kind}{a}" not in found]
    if missing:
        raise ImuFormatError(path, f"missing column(s): {', '.join(missing)}")
    q = {r for r in found if r and r[0] == "q"}
    if q and q != {"qw", "qx", "qy", "qz"} and q != {"q1", "q2", "q3", "q4"}:
        want = ("qw", "qx", "qy", "qz") if q & {"qw", "qx", "qy", "qz"} else ("q1", "q2", "q3", "q4")
        prefix = next(cell.strip().lower()[:-1] for cell, (r, _) in zip(header, roles) if r in want)
        missing = [prefix + r[1] for r in want if r not in q]
        raise ImuFormatError(path, f"orientation columns incomplete, missing: {', '.join(missing)}")


def read_csv(path, fmt: str = "myo", *, options: CsvOptions = DEFAULT_OPTIONS, rate_hz=None,
             limits: Limits | None = None) -> Recording:  # fmt: skip
    """Any Myo-style or SI CSV as a ``Recording`` in SI units; ``fmt`` ("myo" or "si") sets
    the units assumed where neither the header, the data nor ``options`` tell."""
    path = Path(path)
    notes: list[str] = []
    cols, hints, named_quat, _ = _table(path, options, notes)
    with np.errstate(invalid="ignore", divide="ignore"):  # damaged rows are NaN; from_samples judges them
        t, gyr, acc, quat, units = _convert_units(path, cols, hints, options, _DEFAULTS[fmt], named_quat)
    if limits is None:
        limits = Limits(gyr_range=MYO_GYR_RANGE, acc_range=MYO_ACC_RANGE) if fmt == "myo" else Limits()
    return from_samples(t, gyr, acc, quat, source=str(path), fmt=fmt, rate_hz=rate_hz, limits=limits,
                        notes=notes, layout=units)  # fmt: skip


def read_myo_csv(path, *, rate_hz=None, limits: Limits | None = None, options: CsvOptions = DEFAULT_OPTIONS):
    """A Myo CSV (any of the usual exports) as a ``Recording``."""
    return read_csv(path, "myo", options=options, rate_hz=rate_hz, limits=limits)


def read_si_csv(path, *, rate_hz=None, limits: Limits | None = None, options: CsvOptions = DEFAULT_OPTIONS):
    """An SI CSV (t s, gyroscope rad/s, accelerometer m/s^2, optional quaternion) as a ``Recording``."""
    return read_csv(path, "si", options=options, rate_hz=rate_hz, limits=limits)


# -- Myo Data Capture: one file per sensor --------------------------------------------------
_CAPTURE = re.compile(r"(gyro|accelerometer|orientation)(.*)\.csv", re.IGNORECASE)


def _capture_set(path: Path):
    """{sensor: path} of a Myo Data Capture set that ``path`` (a file of it, or its folder) belongs to."""
    if path.is_dir():
        gyros = sorted(p for p in path.iterdir() if _CAPTURE.fullmatch(p.name) and p.name.lower().startswith("gyro"))
        if len(gyros) != 1:
            what = "no" if not gyros else f"{len(gyros)}"
            raise ImuFormatError(
                path,
                f"is a directory with {what} Myo Data Capture gyro-*.csv file(s): pass one recording file",
            )
        path = gyros[0]
    m = _CAPTURE.fullmatch(path.name)
    if not m:
        raise ImuFormatError(path, "not a Myo Data Capture file (gyro-*.csv, accelerometer-*.csv, orientation-*.csv)")
    found = {}
    for sensor in ("gyro", "accelerometer", "orientation"):
        for candidate in path.parent.iterdir():
            cm = _CAPTURE.fullmatch(candidate.name)
            if cm and cm.group(1).lower() == sensor and cm.group(2) == m.group(2):
                found[sensor] = candidate
    for sensor in ("gyro", "accelerometer"):
        if sensor not in found:
            raise ImuFormatError(path, f"Myo Data Capture set without its {sensor}{m.group(2)}.csv beside it")
    return found


def _capture_file(path: Path, width: int, notes: list):
    text = _decode(path, _read_bytes(path), notes)
    delimiter, rows, line_no = _split_lines(path, text)
    header = [c.lower() for c in rows[0]]
    want = ["timestamp", "x", "y", "z", "w"][:width]
    if header[:width] != want:
        raise ImuFormatError(path, f"expected the header {','.join(want)}, got '{','.join(rows[0])[:60]}'")
    data = rows[1:]
    if data and len(data[-1]) < len(header):
        notes.append(f"{path.name}: dropped the last line (line {line_no[-1]}), cut short")
        data = data[:-1]
    if not data:
        raise ImuFormatError(path, "header only, no data rows")
    out = np.empty((len(data), width))
    for r, row in enumerate(data):
        if len(row) != len(header):
            raise ImuFormatError(path, f"data row {r + 1} has {len(row)} fields, the header has {len(header)}")
        for c in range(width):
            try:
                out[r, c] = _number(row[c], False)
            except ValueError:
                raise ImuFormatError(path, f"data row {r + 1}, column {want[c]}: {row[c][:20]!r} is not a number") from None
    return out


def read_myo_capture(path, *, rate_hz=None, limits: Limits | None = None,
                     options: CsvOptions = DEFAULT_OPTIONS) -> Recording:  # fmt: skip
    """A Myo Data Capture set (gyro-, accelerometer- and optional orientation- file) as a ``Recording``.

    The accelerometer and the quaternion are interpolated onto the gyroscope's timestamps.
    """
    path = Path(path)
    files = _capture_set(path)
    notes: list[str] = []
    gyro = _capture_file(files["gyro"], 4, notes)
    accel = _capture_file(files["accelerometer"], 4, notes)
    ori = _capture_file(files["orientation"], 5, notes) if "orientation" in files else None

    def onto(stamps, table, name):
        ok = np.isfinite(table[:, 0])
        st, vals = table[ok, 0], table[ok, 1:]
        order = np.argsort(st, kind="stable")
        st, vals = st[order], vals[order]
        if len(st) < 2 or np.any(np.diff(st) < 0):
            raise ImuFormatError(files[name], "fewer than 2 usable timestamps")
        return np.stack([np.interp(stamps, st, vals[:, i]) for i in range(vals.shape[1])], axis=1)

    stamps = gyro[:, 0]
    cols = {"t": stamps, "g": gyro[:, 1:], "a": onto(stamps, accel, "accelerometer")}
    if ori is not None:
        cols["q"] = onto(stamps, ori, "orientation")[:, [3, 0, 1, 2]]  # x,y,z,w -> w,x,y,z
    with np.errstate(invalid="ignore", divide="ignore"):
        t, gyr, acc, quat, units = _convert_units(files["gyro"], cols, {}, options, _DEFAULTS["myo"], True)
    used = ", ".join(p.name for p in files.values())
    return from_samples(t, gyr, acc, quat, source=str(path), fmt="myo-capture", rate_hz=rate_hz,
                        limits=limits or Limits(gyr_range=MYO_GYR_RANGE, acc_range=MYO_ACC_RANGE),
                        notes=notes, layout=f"{units}; files {used}")  # fmt: skip


# -- detection ---------------------------------------------------------------------------
def detect_format(path) -> str:
    """``"myo"``, ``"si"``, ``"myo-capture"`` or ``"broad"`` from the file's first bytes or its header."""
    path = Path(path)
    if path.is_dir():
        _capture_set(path)  # raises unless the folder holds one capture set
        return "myo-capture"
    head = _read_bytes(path)
    if head.startswith(_HDF5_SIGNATURE):
        return "broad"
    _, rows, _ = _split_lines(path, _decode(path, head, []))
    header = [c.strip().lower() for c in rows[0]]
    if header[:4] == ["timestamp", "x", "y", "z"] and _CAPTURE.fullmatch(path.name):
        return "myo-capture"
    if "t" in header and any(c.startswith("gyr_") for c in header):
        return "si"
    return "myo"


def read_broad(path, *, rate_hz=None, limits: Limits | None = None, options: CsvOptions = DEFAULT_OPTIONS) -> Recording:
    """A BROAD HDF5 trial as a ``Recording``; ``quat`` is the optical ground truth (ENU)."""
    path = Path(path)
    _read_bytes(path)
    try:
        import h5py
    except ImportError:
        raise ImuFormatError(path, "reading BROAD HDF5 needs the optional package h5py (pip install h5py)") from None
    try:
        with h5py.File(path, "r") as f:
            missing = [name for name in ("imu_gyr", "imu_acc") if name not in f]
            if missing:
                raise ImuFormatError(path, f"missing dataset(s): {', '.join(missing)}")
            if "sampling_rate" not in f.attrs:
                raise ImuFormatError(path, "missing attribute sampling_rate")
            rate = float(np.asarray(f.attrs["sampling_rate"]).reshape(-1)[0])
            gyr = np.asarray(f["imu_gyr"], dtype=float)
            acc = np.asarray(f["imu_acc"], dtype=float)
            quat = np.asarray(f["opt_quat"], dtype=float) if "opt_quat" in f else None
            movement = np.asarray(f["movement"], dtype=bool).reshape(-1) if "movement" in f else None
    except ImuFormatError:
        raise
    except (OSError, RuntimeError, ValueError, TypeError, KeyError) as err:  # h5py's errors on damaged files
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ImuFormatError(path, f"cannot read HDF5: {first}") from None
    if not np.isfinite(rate) or rate <= 0:
        raise ImuFormatError(path, f"sampling_rate {rate!r} is not a positive number")
    if gyr.ndim != 2 or gyr.shape[1:] != (3,):
        raise ImuFormatError(path, f"imu_gyr has shape {gyr.shape}, expected (N, 3)")
    t = np.arange(len(gyr)) / rate
    return from_samples(
        t, gyr, acc, quat, movement, source=str(path), fmt="broad", rate_hz=rate_hz, limits=limits or Limits(),
        layout=f"units: rad/s and m/s^2 (BROAD), {rate:g} Hz",
    )


_READERS = {"myo": read_myo_csv, "si": read_si_csv, "myo-capture": read_myo_capture, "broad": read_broad}


def load_recording(
    path, fmt: str = "auto", *, rate_hz: float | None = None, limits: Limits | None = None,
    options: CsvOptions = DEFAULT_OPTIONS,
) -> Recording:  # fmt: skip
    """Reads an IMU file (``fmt`` one of FORMATS) into a checked ``Recording``.

    Every problem with the file raises ``ImuFormatError`` whose ``str()`` is one line naming
    the file; defects that were bridged are listed in ``Recording.warnings`` and the columns
    and units used in ``Recording.layout``. ``rate_hz`` forces the rate of the uniform output
    clock (default: the file's mean rate); ``options`` overrides unit and column detection.
    """
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {fmt!r}")
    path = Path(path)
    if fmt == "auto":
        fmt = detect_format(path)
    elif path.is_dir() and fmt != "myo-capture":
        raise ImuFormatError(path, "is a directory, not a recording file")
    return _READERS[fmt](path, rate_hz=rate_hz, limits=limits, options=options)


# -- writers -----------------------------------------------------------------------------
def write_myo_csv(path, t, gyr, acc, quat=None) -> Path:
    """Writes samples as a Myo CSV: t s -> integer microseconds, rad/s -> deg/s, m/s^2 -> g.

    Values are rounded to the armband's raw resolution (1/16 deg/s, 1/2048 g, 1/16384), as a
    real recording would be; without ``quat`` the orientation columns hold the identity.
    """
    path = Path(path)
    t = np.asarray(t, dtype=float)
    n = len(t)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if quat is None else np.asarray(quat, dtype=float)
    g = np.round(np.rad2deg(np.asarray(gyr, dtype=float)) * MYO_GYR_SCALE) / MYO_GYR_SCALE
    a = np.round(np.asarray(acc, dtype=float) / GRAVITY * MYO_ACC_SCALE) / MYO_ACC_SCALE
    q = np.round(quat * MYO_QUAT_SCALE) / MYO_QUAT_SCALE
    stamps = np.round(t * 1e6).astype(np.int64)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(MYO_COLUMNS)
        for i in range(n):
            w.writerow(
                [i, stamps[i], *(f"{v:.6f}" for v in (q[i, 1], q[i, 2], q[i, 3], q[i, 0]))]
                + [f"{v:.4f}" for v in g[i]]
                + [f"{v:.6f}" for v in a[i]]
            )
    return path


def write_si_csv(path, t, gyr, acc, quat=None) -> Path:
    """Writes samples as an SI CSV (t s, gyroscope rad/s, accelerometer m/s^2, optional quaternion)."""
    path = Path(path)
    cols = [np.asarray(t, dtype=float)[:, None], np.asarray(gyr, dtype=float), np.asarray(acc, dtype=float)]
    header = list(SI_COLUMNS)
    if quat is not None:
        cols.append(np.asarray(quat, dtype=float))
        header += list(SI_QUAT_COLUMNS)
    np.savetxt(path, np.concatenate(cols, axis=1), delimiter=",", header=",".join(header), comments="", fmt="%.9g")
    return path
