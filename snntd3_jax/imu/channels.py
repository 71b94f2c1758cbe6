"""Which channel of a live stream holds what: the layout from channel labels, units and types, or from --imu-columns.

A stream's channels are named as a CSV's columns are (``io.py``): ``gyro_x``, ``acc_x``,
``quat_w`` and the other spellings the file readers know, a unit in the label or in the
channel's ``unit`` element, and where a label alone says nothing (``X``), the channel's
``type`` before it (``Gyroscope`` + ``X``). ``--imu-columns`` names the roles instead, one per
channel (``t`` or ``-`` skips one: a stream's time is its own timestamps).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from snntd3_jax.imu.io import ROLES, _roles_from_header, _unit_of
from snntd3_jax.imu.lsl import Channel
from snntd3_jax.imu.recording import ImuFormatError

# the units a stream's values are taken in where neither an option nor the metadata say and
# the data do not tell: SI, as LSL's conventions and our sender use
STREAM_DEFAULTS = {"name": "stream", "t": "s", "g": "rad/s", "a": "m/s2"}
NEEDED = ("gx", "gy", "gz", "ax", "ay", "az")


@dataclass(frozen=True)
class ChannelLayout:
    """Channel indices by sensor, the units the metadata name, and a line saying where the layout came from."""

    gyro: tuple[int, int, int]
    acc: tuple[int, int, int]
    quat: tuple[int, int, int, int] | None = None  # w, x, y, z (or 1..4 when quat_named is False)
    quat_named: bool = True  # the labels say which component is w
    hints: dict = field(default_factory=dict)  # {"g": unit, "a": unit} named by the metadata
    text: str = ""

    def split(self, sample):
        """(gyr (3,), acc (3,), quat (4,) or None) of one sample's values, as sent."""
        v = np.asarray(sample, dtype=float)
        quat = v[list(self.quat)] if self.quat is not None else None
        return v[list(self.gyro)], v[list(self.acc)], quat

    def reader(self, units):
        """A function of one sample's values as sent -> (gyr rad/s, acc m/s^2, quat w, x, y, z or None),
        lists of floats: what ``units.apply`` makes of ``split``, as one multiplication and one gather."""
        from snntd3_jax.imu.io import ACC_UNITS, GYRO_UNITS, MYO_QUAT_SCALE

        quat = list(self.quat or ())
        if quat and units.quat_order == "xyzw":
            quat = [quat[3], quat[0], quat[1], quat[2]]
        index = np.array(list(self.gyro) + list(self.acc) + quat)
        scale = np.array([GYRO_UNITS[units.gyro]] * 3 + [ACC_UNITS[units.acc]] * 3
                         + [1.0 / MYO_QUAT_SCALE if units.quat_raw else 1.0] * len(quat))  # fmt: skip

        def read(sample):
            v = (np.asarray(sample, dtype=float)[index] * scale).tolist()  # floats on: cheaper than arrays of 3
            return v[:3], v[3:6], (v[6:] if quat else None)

        return read


def parse_stream_columns(text: str) -> tuple[str, ...]:
    """``"gx,gy,gz,ax,ay,az"`` -> roles, one per channel; ValueError naming the problem."""
    roles = tuple(c.strip().lower() for c in str(text).split(","))
    bad = [c for c in roles if c not in ROLES]
    if bad:
        raise ValueError(f"unknown column role(s) {', '.join(bad)}: use {','.join(ROLES)}")
    for need in NEEDED:
        if roles.count(need) != 1:
            raise ValueError(f"columns must name {need} exactly once")
    quat = [r for r in roles if r.startswith("q")]
    if quat and sorted(quat) != sorted(("qw", "qx", "qy", "qz")):
        raise ValueError("columns must name all of qw,qx,qy,qz or none")
    return roles


def _roles(channels: list[Channel]) -> list[tuple[str | None, str | None]]:
    """(role, unit hint) per channel from the labels (read together, as a CSV header is), or
    from a channel's type and label where its label alone names nothing."""
    out = []
    for channel, (role, hint) in zip(channels, _roles_from_header([c.label for c in channels])):
        if role is None and channel.type:
            kind = re.sub(r"[^a-z]+", "", channel.type.lower())
            ((role, hint),) = _roles_from_header([f"{kind}_{channel.label}"])
        if role is None or role == "t":
            out.append((None, None))
            continue
        sensor = {"g": "gyro", "a": "acc"}.get(role[0])
        if sensor and channel.unit and (named := _unit_of(channel.unit, sensor)):
            hint = named
        out.append((role, hint))
    return out


def _describe(source, count, channels, stream_type):
    labels = ", ".join(c.label or "?" for c in channels[:8]) + (", ..." if len(channels) > 8 else "")
    return f"{count} channel(s) of type {stream_type or '(none)'}" + (f": {labels}" if channels else "")


def layout_from_channels(source: str, count: int, channels: list[Channel], columns=None, stream_type: str = "") -> ChannelLayout:
    """The layout of a stream of ``count`` channels with metadata ``channels`` (or roles ``columns``).

    Raises ImuFormatError (one line) when the roles do not give three gyroscope and three
    accelerometer channels (and a whole quaternion or none), or ``columns`` has the wrong length.
    """
    if columns is not None:
        if len(columns) != count:
            raise ImuFormatError(source, f"the stream has {count} channel(s) but --imu-columns names {len(columns)}")
        roles = [(r if r not in ("-", "t") else None, None) for r in columns]
        how = "named by --imu-columns"
    else:
        if not any(c.label for c in channels):
            raise ImuFormatError(
                source,
                f"{_describe(source, count, [], stream_type)} without channel labels in its metadata: "
                f"name them with --imu-columns (e.g. gx,gy,gz,ax,ay,az)",
            )
        if len(channels) != count:
            raise ImuFormatError(source, f"the stream declares {count} channel(s) but its metadata describes {len(channels)}")
        roles = _roles(channels)
        how = "from the stream's channel labels"
    index, hints = {}, {}
    for i, (role, hint) in enumerate(roles):
        if role is not None and role not in index:
            index[role] = i
            if hint and role[0] in "ga":
                hints.setdefault(role[0], hint)
    if not any(r in index for r in NEEDED):
        raise ImuFormatError(
            source,
            f"{_describe(source, count, channels, stream_type)}: no gyroscope or accelerometer channel; "
            "not an IMU stream? (name its channels with --imu-columns)",
        )
    missing = [r for r in NEEDED if r not in index]
    if missing:
        raise ImuFormatError(source, f"{_describe(source, count, channels, stream_type)}: missing channel(s) {', '.join(missing)}")
    quat, named = None, True
    if all(f"q{c}" in index for c in "wxyz"):
        quat = tuple(index[f"q{c}"] for c in "wxyz")
    elif all(f"q{c}" in index for c in "1234"):
        quat, named = tuple(index[f"q{c}"] for c in "1234"), False
    elif any(r.startswith("q") for r in index):
        raise ImuFormatError(source, f"{_describe(source, count, channels, stream_type)}: the quaternion's channels are incomplete")
    used = [r for r in (*NEEDED, "qw", "qx", "qy", "qz", "q1", "q2", "q3", "q4") if r in index]
    text = f"channels: {','.join(used)} at {','.join(str(index[r]) for r in used)} ({how})"
    return ChannelLayout(tuple(index[r] for r in NEEDED[:3]), tuple(index[r] for r in NEEDED[3:]), quat, named, hints, text)
