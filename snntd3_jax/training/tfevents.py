"""TensorBoard scalar events written without TensorBoard, torch or protobuf.

A run's ``tensorboard/`` folder gets one ``events.out.tfevents.*`` file, the format that
TensorBoard reads: TFRecord framing (a little-endian uint64 length, its masked CRC-32C, the
record, the record's masked CRC-32C) around ``tensorflow.Event`` messages, encoded here by
hand: the first names the file version, each later one holds one scalar (``Summary.Value`` with
a tag and a ``simple_value``) at a step. Writing it in a few lines of Python means that no
training run imports torch (``torch.utils.tensorboard``'s import loads libtorch, seconds on a
GPU host, on a thread that would share the interpreter with the loop that starts the chunks).

``read_scalars`` reads such a file back, checking every CRC, so that a damaged or cut file
says where instead of giving wrong figures.
"""

from __future__ import annotations

import socket
import struct
import time
from pathlib import Path

FILE_VERSION = b"brain.Event:2"


def _crc32c_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1  # Castagnoli, reflected
        table.append(crc)
    return table


_TABLE = _crc32c_table()


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _TABLE[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def masked_crc(data: bytes) -> int:
    """TFRecord's CRC: CRC-32C rotated right by 15 bits plus a constant."""
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(value: int) -> bytes:
    value &= 0xFFFFFFFFFFFFFFFF  # int64 as protobuf encodes it (negative: ten bytes)
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _field(number: int, payload: bytes) -> bytes:
    """A length-delimited field (wire type 2)."""
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def event(wall_time: float, step: int = 0, *, file_version: bytes | None = None,
          scalar: tuple[str, float] | None = None) -> bytes:
    """One encoded ``Event``: wall_time (1, double), step (2, int64), file_version (3) or a
    summary (5) holding one value: tag (1) and simple_value (2, float)."""
    out = b"\x09" + struct.pack("<d", wall_time)
    if step:
        out += b"\x10" + _varint(step)
    if file_version is not None:
        out += _field(3, file_version)
    if scalar is not None:
        tag, value = scalar
        value_msg = _field(1, tag.encode()) + b"\x15" + struct.pack("<f", value)
        out += _field(5, _field(1, value_msg))
    return out


def record(data: bytes) -> bytes:
    length = struct.pack("<Q", len(data))
    return length + struct.pack("<I", masked_crc(length)) + data + struct.pack("<I", masked_crc(data))


class EventWriter:
    """``SummaryWriter``'s ``add_scalar`` and ``close`` for ``path`` (a folder, made if missing)."""

    def __init__(self, path: Path | str):
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        now = time.time()
        self.path = path / f"events.out.tfevents.{int(now)}.{socket.gethostname()}"
        self.file = open(self.path, "ab")
        self.file.write(record(event(now, file_version=FILE_VERSION)))
        self.file.flush()

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self.file.write(record(event(time.time(), int(step), scalar=(tag, float(value)))))

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        if not self.file.closed:
            self.file.close()


# -- reading back ------------------------------------------------------------------------------
def _read_varint(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        value |= (byte & 0x7F) << shift
        at, shift = at + 1, shift + 7
        if not byte & 0x80:
            return value, at


def _fields(data: bytes):
    """(number, wire type, value) of each field of one message: ints, bytes or 4/8-byte chunks."""
    at = 0
    while at < len(data):
        key, at = _read_varint(data, at)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, at = _read_varint(data, at)
        elif wire == 1:
            value, at = data[at:at + 8], at + 8
        elif wire == 2:
            size, at = _read_varint(data, at)
            value, at = data[at:at + size], at + size
        elif wire == 5:
            value, at = data[at:at + 4], at + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")
        yield number, wire, value


def records(path: Path | str) -> list[bytes]:
    """The records of a TFRecord file; ValueError naming the offset of a bad CRC or a cut record."""
    data, out, at = Path(path).read_bytes(), [], 0
    while at < len(data):
        if at + 12 > len(data):
            raise ValueError(f"{path}: record at byte {at} cut short")
        length_bytes = data[at:at + 8]
        (length,) = struct.unpack("<Q", length_bytes)
        (length_crc,) = struct.unpack("<I", data[at + 8:at + 12])
        if length_crc != masked_crc(length_bytes):
            raise ValueError(f"{path}: bad length CRC at byte {at}")
        body = data[at + 12:at + 12 + length]
        if at + 16 + length > len(data):
            raise ValueError(f"{path}: record at byte {at} cut short")
        (body_crc,) = struct.unpack("<I", data[at + 12 + length:at + 16 + length])
        if body_crc != masked_crc(body):
            raise ValueError(f"{path}: bad data CRC in the record at byte {at}")
        out.append(body)
        at += 16 + length
    return out


def read_scalars(path: Path | str) -> list[tuple[str, int, float]]:
    """(tag, step, value) of each scalar event of an events file, in the file's order."""
    out = []
    for body in records(path):
        step, summary = 0, None
        for number, wire, value in _fields(body):
            if number == 2 and wire == 0:
                step = value - (1 << 64) if value >= 1 << 63 else value
            elif number == 5 and wire == 2:
                summary = value
        if summary is None:
            continue
        for number, _, value_msg in _fields(summary):
            if number != 1:
                continue
            tag, simple = None, None
            for n, w, v in _fields(value_msg):
                if n == 1 and w == 2:
                    tag = v.decode()
                elif n == 2 and w == 5:
                    (simple,) = struct.unpack("<f", v)
            if tag is not None and simple is not None:
                out.append((tag, step, simple))
    return out


__all__ = ["EventWriter", "crc32c", "masked_crc", "read_scalars", "records"]
