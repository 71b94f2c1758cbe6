"""The Lab Streaming Layer (LSL) side of a live IMU: finding a stream, its channel metadata, outlets.

LSL (https://labstreaminglayer.org) carries sampled data between programs: an outlet
announces a stream (name, type, channel count, nominal rate, source id, and an XML
description), inlets find it and receive samples, each with a timestamp in seconds on the
sender's ``local_clock``. Channel metadata follows the XDF convention: the description holds
``channels/channel`` elements with ``label``, ``unit`` and ``type`` children.

``pylsl`` (the optional extra ``live``, which ships liblsl in its wheel) is imported only
here and only when a stream is used; ``require_pylsl`` turns its absence into one line.

``configure(scope)`` sets liblsl's configuration before its first use: ``"machine"`` (the
default of our tools) keeps discovery and data on this computer's loopback, ``"network"``
is liblsl's own default, discovery by multicast over the local network. Both silence
liblsl's log on stderr (it reports reconnection attempts there), so that problems reach
the user as our one-line messages. Where the user set ``LSLAPICFG`` (liblsl's own way to
name a configuration file), that file is used as it is.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

from snntd3_jax.imu.recording import ImuFormatError

INSTALL = 'pip install -e ".[live]"'
SCOPES = ("machine", "network")
DEFAULT_TYPE = "IMU"
_LOG_QUIET = "[log]\nlevel = -3\n"  # liblsl (loguru) levels: -3 fatal only ... 9 everything
_MACHINE = "[ports]\nIPv6 = disable\n[multicast]\nResolveScope = machine\nListenAddress = 127.0.0.1\n"
_configured: str | None = None


class LslUnavailable(ImportError):
    """pylsl is not installed; ``str()`` is the one line that says how to install it."""


class StreamNotFound(ImuFormatError):
    """No stream matched within the timeout; ``str()`` is one line."""


def require_pylsl():
    """The ``pylsl`` module; ``LslUnavailable`` (one line naming the install command) without it."""
    try:
        import pylsl
    except ImportError:
        raise LslUnavailable(f"live streams need the optional package pylsl: {INSTALL}") from None
    except OSError as err:  # the wheel's liblsl could not be loaded
        raise LslUnavailable(f"pylsl is installed but its liblsl cannot be loaded ({err}); reinstall it: {INSTALL}") from None
    return pylsl


def configure(scope: str = "machine"):
    """Configures liblsl (see the module docstring) before its first use; returns pylsl.

    liblsl reads its configuration once per process, so only the first call's ``scope``
    counts; a later call with another scope raises ValueError.
    """
    global _configured
    if scope not in SCOPES:
        raise ValueError(f"scope must be one of {', '.join(SCOPES)}, got {scope!r}")
    pylsl = require_pylsl()
    if _configured is None:
        if not os.environ.get("LSLAPICFG"):
            pylsl.set_config_content(_LOG_QUIET + (_MACHINE if scope == "machine" else ""))
        _configured = scope
    elif _configured != scope:
        raise ValueError(f"liblsl is already configured for scope {_configured!r} in this process")
    return pylsl


@dataclass(frozen=True)
class StreamQuery:
    """What ``lsl:...`` names: a stream property (name or type) and its value."""

    prop: str
    value: str

    def __str__(self) -> str:
        return f"lsl:{self.value}" if self.prop == "name" else f"lsl:{self.prop}={self.value}"


def parse_source(text: str) -> StreamQuery | None:
    """``"lsl:NAME"``, ``"lsl:name=NAME"``, ``"lsl:type=TYPE"`` -> a StreamQuery; None for anything
    not starting with ``lsl:``; ValueError for an empty name or an unknown property."""
    if not str(text).startswith("lsl:"):
        return None
    rest = str(text)[4:].strip()
    prop, value = "name", rest
    if "=" in rest:
        prop, value = (part.strip() for part in rest.split("=", 1))
        if prop not in ("name", "type", "source_id"):
            raise ValueError(f"lsl:{rest}: the property must be name, type or source_id, got {prop!r}")
    if not value:
        raise ValueError("lsl: needs a stream name (lsl:NAME) or type (lsl:type=TYPE)")
    return StreamQuery(prop, value)


class StreamWatch:
    """A continuous resolver for ``query``, kept open while one waits for a stream: liblsl's
    discovery answers a resolver only after its first rounds of queries, which take longer on a
    busy host, so a waiter polls one watch instead of opening resolver after resolver. Close it
    (or use it as a context manager) when done."""

    def __init__(self, query: StreamQuery):
        self._resolver = require_pylsl().ContinuousResolver(query.prop, query.value)

    def seen(self, skip_uids: tuple[str, ...] = ()) -> list:
        """The StreamInfos seen so far, less those whose uid is in ``skip_uids``."""
        return [info for info in self._resolver.results() if info.uid() not in skip_uids]

    def close(self) -> None:
        self._resolver = None

    def __enter__(self) -> "StreamWatch":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def resolve(query: StreamQuery, timeout_s: float, *, skip_uids: tuple[str, ...] = (), poll_s: float = 0.05) -> list:
    """The StreamInfos matching ``query`` seen within ``timeout_s`` s (as soon as one is), less those
    whose uid is in ``skip_uids`` (an outlet that closed, still announced for a while).

    A StreamWatch polled against our own deadline: ``pylsl.resolve_byprop`` that finds nothing
    overruns its timeout by seconds when discovery is limited to this machine.
    """
    deadline = time.monotonic() + max(timeout_s, 0.0)
    with StreamWatch(query) as watch:
        while True:
            found = watch.seen(skip_uids)
            if found or time.monotonic() >= deadline:
                return found
            time.sleep(min(poll_s, max(deadline - time.monotonic(), 0.0)))


def find_stream(query: StreamQuery, timeout_s: float):
    """(StreamInfo, note): the first stream matching ``query`` within ``timeout_s`` s; the note
    says when several matched (the one taken is named). StreamNotFound after the timeout."""
    pylsl = require_pylsl()
    found = resolve(query, timeout_s)
    if not found:
        others = sorted({f"{s.name()} ({s.type()})" for s in pylsl.resolve_streams(wait_time=0.2)})
        seen = f"; streams seen: {', '.join(others)[:200]}" if others else "; no LSL stream is visible"
        raise StreamNotFound(str(query), f"no stream with {query.prop} {query.value!r} appeared within {timeout_s:g} s{seen}")
    info = found[0]
    note = ""
    if len(found) > 1:
        note = f"{len(found)} streams match {query}; following the first, source id {info.source_id() or '(none)'}"
    return info, note


@dataclass(frozen=True)
class Channel:
    """One channel's metadata (empty strings where the stream does not say)."""

    label: str = ""
    unit: str = ""
    type: str = ""


def read_channels(info) -> list[Channel]:
    """The ``desc/channels/channel`` entries of a StreamInfo (a full one, from ``inlet.info()``)."""
    out = []
    channel = info.desc().child("channels").child("channel")
    while not channel.empty():
        out.append(Channel(channel.child_value("label"), channel.child_value("unit"), channel.child_value("type")))
        channel = channel.next_sibling("channel")
    return out


def stream_info(name: str, stream_type: str, channels: list[Channel], rate_hz: float, source_id: str = "", *,
                manufacturer: str = "snntd3_jax"):  # fmt: skip
    """A float64 StreamInfo with the XDF-style channel description."""
    pylsl = require_pylsl()
    info = pylsl.StreamInfo(name, stream_type, len(channels), rate_hz, "double64", source_id)
    desc = info.desc()
    desc.append_child_value("manufacturer", manufacturer)
    parent = desc.append_child("channels")
    for c in channels:
        node = parent.append_child("channel")
        node.append_child_value("label", c.label)
        if c.unit:
            node.append_child_value("unit", c.unit)
        if c.type:
            node.append_child_value("type", c.type)
    return info
