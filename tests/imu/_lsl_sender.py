"""The live tests' sender: parts of a stream published under one name over the loopback.

    python -m tests.imu._lsl_sender NAME --speed 5 --pause-s 0.5 --split-s 3.0 --gap-s 0.1 --reopen

runs it in a process of its own (the synthetic stream of seed 3 split in two at ``--split-s``):
liblsl can crash a process that destroys an outlet while a resolver or an inlet of the same
process is busy with it, as the reopen test does mid-stream, so that test sends from here.
It prints ``OUTLET`` once the first outlet is open, then ``DONE``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from snntd3_jax.imu.lsl import configure
from snntd3_jax.imu.stream import Samples, imu_samples, open_outlet, publish
from snntd3_jax.imu.synthetic import SyntheticConfig, synthetic_stream

SHORT = SyntheticConfig(n_holds=1, rest_s=2.0)  # about 5 s of stream


def samples(config: SyntheticConfig = SHORT, seed: int = 3) -> Samples:
    raw, _, _ = synthetic_stream(seed, config)
    return imu_samples(raw.t, raw.gyr, raw.acc, raw.quat, rate_hz=config.rate_hz)


def split(stream: Samples, at_s: float, gap_s: float = 0.0) -> tuple[Samples, Samples]:
    """(head, tail) of ``stream`` at ``at_s`` s, the tail's clock moved ``gap_s`` later."""
    k = int(np.searchsorted(stream.t - stream.t[0], at_s))
    head = Samples(stream.t[:k], stream.values[:k], stream.channels, stream.rate_hz)
    tail = Samples(stream.t[k:] + gap_s, stream.values[k:], stream.channels, stream.rate_hz)
    return head, tail


def send(parts, name: str, *, speed: float = 10.0, pause_s: float = 0.0, reopen: bool = False, linger_s: float = 0.3,
         opened=lambda: None) -> None:
    """Publishes ``parts`` one after the other under ``name``; between parts it pauses, closing the
    outlet and opening a new one with the same source id if ``reopen``. ``opened()`` runs once the
    first outlet is open."""
    from pylsl import local_clock

    outlet = open_outlet(parts[0], name, source_id=f"test-{name}")
    opened()
    outlet.wait_for_consumers(10.0)
    start = None
    for i, part in enumerate(parts):
        if i:
            if reopen:
                del outlet
                time.sleep(pause_s)
                outlet = open_outlet(part, name, source_id=f"test-{name}")
                outlet.wait_for_consumers(10.0)
            else:
                time.sleep(pause_s)
        start = local_clock() if start is None else start
        t0 = part.t[0] - parts[0].t[0]  # stamps keep the recording's clock across the parts
        publish(outlet, part, speed=speed, start=start + t0)
    time.sleep(linger_s)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("name")
    parser.add_argument("--speed", type=float, default=10.0)
    parser.add_argument("--pause-s", type=float, default=0.0)
    parser.add_argument("--split-s", type=float, default=3.0)
    parser.add_argument("--gap-s", type=float, default=0.0)
    parser.add_argument("--reopen", action="store_true")
    args = parser.parse_args()
    configure("machine")  # loopback only, liblsl quiet, as the tests
    send(list(split(samples(), args.split_s, args.gap_s)), args.name, speed=args.speed, pause_s=args.pause_s,
         reopen=args.reopen, opened=lambda: print("OUTLET", flush=True))
    print("DONE", flush=True)


if __name__ == "__main__":
    main()
