"""Publish an IMU recording as a Lab Streaming Layer stream, paced by its own timestamps.

    python -m snntd3_jax.imu.stream tests/data/myo_spec_2s.csv --name arm
    python -m snntd3_jax.imu.stream synthetic --seed 3 --speed 10       # ten times real time

Any recording ``load_recording`` reads (Myo exports, SI CSV, Myo Data Capture, BROAD HDF5),
or ``synthetic``: the synthetic Myo-like arm's raw samples at their jittered times. Each
sample is pushed when its time comes (``--speed`` divides the waits) and stamped with the
recording's time on LSL's clock, so the stream's timestamps are the recording's whatever
the pace. Channels are labelled in the stream's description (XDF style: label, unit,
type); ``--units myo`` sends deg/s and g instead of rad/s and m/s^2, ``--no-units`` and
``--no-labels`` leave those out (for receivers that must detect or be told the layout).

The outlet waits for a consumer first (``--wait``), so that the receiver sees the start
(its calibration rest), and stays open ``--linger`` s after the last sample.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from snntd3_jax.imu.lsl import DEFAULT_TYPE, SCOPES, Channel, LslUnavailable, configure, stream_info
from snntd3_jax.imu.recording import GRAVITY, ImuFormatError

PROG = "python -m snntd3_jax.imu.stream"
_UNITS = {"si": (("rad/s", 1.0), ("m/s^2", 1.0)), "myo": (("deg/s", 180.0 / math.pi), ("g", 1.0 / GRAVITY))}


@dataclass(frozen=True, eq=False)
class Samples:
    """What a stream sends: times, one row of values per time, and the channels' metadata."""

    t: np.ndarray  # (N,) s, increasing (the recording's clock)
    values: np.ndarray  # (N, C)
    channels: tuple[Channel, ...]
    rate_hz: float  # nominal rate announced
    source: str = ""


def imu_channels(units: str = "si", quaternion: bool = True) -> tuple[Channel, ...]:
    """Gyroscope x, y, z, accelerometer x, y, z (and quaternion w, x, y, z) in ``units`` (si or myo)."""
    (g_unit, _), (a_unit, _) = _UNITS[units]
    out = [Channel(f"gyro_{a}", g_unit, "Gyroscope") for a in "xyz"] + [Channel(f"acc_{a}", a_unit, "Accelerometer") for a in "xyz"]
    if quaternion:
        out += [Channel(f"quat_{c}", "", "Orientation") for c in "wxyz"]
    return tuple(out)


def imu_samples(t, gyr, acc, quat=None, *, rate_hz: float, units: str = "si", source: str = "") -> Samples:
    """``Samples`` of SI arrays (t (N,) s, gyr (N, 3) rad/s, acc (N, 3) m/s^2, quat (N, 4) or None) in ``units``."""
    (_, g_scale), (_, a_scale) = _UNITS[units]
    cols = [np.asarray(gyr, dtype=float) * g_scale, np.asarray(acc, dtype=float) * a_scale]
    if quat is not None:
        cols.append(np.asarray(quat, dtype=float))
    return Samples(np.asarray(t, dtype=float), np.concatenate(cols, axis=1), imu_channels(units, quat is not None), float(rate_hz), source)


def load_samples(path: str, *, units: str = "si", quaternion: bool = True, seed: int = 0, fmt: str = "auto",
                 holds: int | None = None) -> Samples:  # fmt: skip
    """The samples of a recording file, or of ``"synthetic"`` (its raw samples at their jittered
    times; ``holds``: how many holds it has, default SyntheticConfig's)."""
    if path == "synthetic":
        from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream

        config = SyntheticConfig() if holds is None else SyntheticConfig(n_holds=holds)
        raw, _, _ = synthetic_stream(seed, config)
        quat = raw.quat if quaternion else None
        return imu_samples(raw.t, raw.gyr, raw.acc, quat, rate_hz=config.rate_hz, units=units, source=f"synthetic (seed {seed})")
    from snntd3_jax.imu.io import load_recording

    rec = load_recording(path, fmt=fmt)
    quat = rec.quat if quaternion and rec.quat is not None else None
    return imu_samples(rec.t_start_s + rec.t, rec.gyr, rec.acc, quat, rate_hz=rec.rate_hz, units=units, source=str(path))


def open_outlet(samples: Samples, name: str, stream_type: str = DEFAULT_TYPE, source_id: str = "", *, labels: bool = True,
                units: bool = True):  # fmt: skip
    """A StreamOutlet announcing ``samples``' channels (without labels or units if asked)."""
    from snntd3_jax.imu.lsl import require_pylsl

    pylsl = require_pylsl()
    channels = [Channel(c.label if labels else "", c.unit if units and labels else "", c.type if labels else "")
                for c in samples.channels]  # fmt: skip
    info = stream_info(name, stream_type, channels, samples.rate_hz, source_id) if labels else pylsl.StreamInfo(
        name, stream_type, len(channels), samples.rate_hz, "double64", source_id
    )
    return pylsl.StreamOutlet(info)


def publish(outlet, samples: Samples, *, speed: float = 1.0, stop: threading.Event | None = None, start=None,
            first: int = 0, last: int | None = None) -> int:  # fmt: skip
    """Pushes samples[first:last] through ``outlet`` when their times come; the number pushed.

    The stamps are ``start + (t - t[0])`` on LSL's ``local_clock`` (``start``: now); sample i
    is pushed at ``start + (t_i - t[0]) / speed``. ``stop`` ends it early.
    """
    from snntd3_jax.imu.lsl import require_pylsl

    clock = require_pylsl().local_clock
    start = clock() if start is None else start
    t_rel = samples.t - samples.t[0]
    begin = clock() - t_rel[first] / speed  # so that a later part starts now
    pushed = 0
    for i in range(first, len(samples.t) if last is None else last):
        if stop is not None and stop.is_set():
            break
        wait = begin + t_rel[i] / speed - clock()
        if wait > 0:
            time.sleep(wait)
        outlet.push_sample(samples.values[i].tolist(), start + t_rel[i])
        pushed += 1
    return pushed


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("recording", metavar="{synthetic|PATH}", help="an IMU recording, or synthetic")
    p.add_argument("--name", default=None, help="stream name (default: the file's stem, or synthetic)")
    p.add_argument("--type", default=DEFAULT_TYPE, help=f"stream type (default: {DEFAULT_TYPE})")
    p.add_argument("--source-id", default=None, help="source id, by which receivers recognise a stream that comes back (default: snntd3-NAME)")
    p.add_argument("--speed", type=_positive, default=1.0, help="pace relative to real time (default: 1; 10 sends ten times faster)")
    p.add_argument("--imu-format", choices=("auto", "myo", "si", "myo-capture", "broad"), default="auto", help="format of PATH (default: auto)")
    p.add_argument("--seed", type=int, default=0, help="synthetic: the seed (default: 0)")
    p.add_argument("--holds", type=int, default=None, help="synthetic: the number of holds (default: 50, about 3 minutes)")
    p.add_argument("--units", choices=tuple(_UNITS), default="si", help="si: rad/s and m/s^2 (default); myo: deg/s and g")
    p.add_argument("--no-quaternion", action="store_true", help="send gyroscope and accelerometer only")
    p.add_argument("--no-units", action="store_true", help="leave the units out of the channel metadata")
    p.add_argument("--no-labels", action="store_true", help="send no channel metadata at all")
    p.add_argument("--wait", type=_non_negative, default=30.0, help="seconds to wait for a consumer before sending (default: 30; 0: send at once)")
    p.add_argument("--linger", type=_non_negative, default=0.5, help="seconds the outlet stays open after the last sample (default: 0.5)")
    p.add_argument("--scope", choices=SCOPES, default="machine", help="machine: this computer only (default); network: LSL's multicast discovery")
    return p


def _positive(text):
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def _non_negative(text):
    value = float(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text}")
    return value


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        configure(args.scope)
        samples = load_samples(args.recording, units=args.units, quaternion=not args.no_quaternion, seed=args.seed,
                               fmt=args.imu_format, holds=args.holds)  # fmt: skip
    except (LslUnavailable, ImuFormatError) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    name = args.name or ("synthetic" if args.recording == "synthetic" else Path(args.recording).stem)
    outlet = open_outlet(samples, name, args.type, args.source_id or f"snntd3-{name}", labels=not args.no_labels,
                         units=not args.no_units)  # fmt: skip
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    duration = float(samples.t[-1] - samples.t[0])
    print(f"stream {name!r} (type {args.type}, {samples.values.shape[1]} channels, {samples.rate_hz:g} Hz): "
          f"{len(samples.t)} samples, {duration:.1f} s of {samples.source}", flush=True)  # fmt: skip
    if args.wait > 0 and not _wait_for_consumer(outlet, args.wait, stop):
        print(f"{PROG}: no consumer connected within {args.wait:g} s; nothing sent", file=sys.stderr)
        return 1
    tic = time.perf_counter()
    pushed = publish(outlet, samples, speed=args.speed, stop=stop)
    wall = time.perf_counter() - tic
    stop.wait(args.linger)
    print(f"sent {pushed} samples in {wall:.2f} s" + (" (stopped)" if pushed < len(samples.t) else ""), flush=True)
    return 0


def _wait_for_consumer(outlet, seconds: float, stop: threading.Event) -> bool:
    deadline = time.monotonic() + seconds
    while not stop.is_set() and time.monotonic() < deadline:
        if outlet.wait_for_consumers(min(0.2, max(deadline - time.monotonic(), 0.0))):
            return True
    return False


if __name__ == "__main__":
    sys.exit(main())
