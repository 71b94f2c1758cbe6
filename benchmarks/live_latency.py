"""Following a live IMU stream over the loopback: latency, real-time pace, drift, and the file replay's result.

A sender process (``python -m snntd3_jax.imu.stream``) publishes a synthetic Myo-like
recording of ``--minutes`` at real time; this process follows it with the released SAN
(numpy forward pass) on classic MuJoCo, as ``evaluate.py --imu lsl:NAME`` does. Then the
same recording is replayed from memory as ``evaluate.py --imu synthetic`` replays it, and the
two tracking results are compared. Figures (``snntd3_jax.imu.live`` defines them):

- latency: a sample's pull from the inlet to the action that answers it at the actuators;
- age: the sender's timestamp of the sample to that action (adds the sender's and LSL's delay);
- real-time factor: stream time followed per wall time, and the lag's drift (last tenth of the
  run against the first);
- tracking: the median fingertip-to-target error, live and replayed from the recording.

The targets (p50 <= 1 ms, p99 <= 5 ms, real-time factor 1.00 +- 0.01, tracking within 0.5 mm)
are checked and reported in the JSON (``checks``).

Usage::

    python benchmarks/live_latency.py --json benchmarks/results/live_latency.json    # 10 minutes
    python benchmarks/live_latency.py --minutes 0.5
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from collections.abc import Sequence

from benchmarks._tables import fixed, markdown_table, show_and_save

ROOT = Path(__file__).resolve().parents[1]

TARGETS = {"latency_ms_p50": 1.0, "latency_ms_p99": 5.0, "real_time_factor_tolerance": 0.01, "tracking_mm": 0.5}
MEAN_HOLD_S = 0.5 * (1.5 + 3.0) + 0.5 * (0.8 + 1.5)  # SyntheticConfig: a hold and its reach, on average
NAME = "live-latency-benchmark"  # with the process id: a sender left by another run is never followed


def holds_for(minutes: float, rest_s: float = 5.0) -> int:
    """Holds that make a synthetic recording of about ``minutes``."""
    return max(1, math.ceil((60.0 * minutes - rest_s) / MEAN_HOLD_S))


def measure(minutes: float, seed: int, checkpoint: Path) -> dict:
    """Runs the sender and the follower, then the file replay; the figures as a JSON-ready dict."""
    from snntd3_jax.imu import imu_targets, replay, synthetic_recording
    from snntd3_jax.imu.live import LiveConfig, StopFlag, follow_stream, stop_on_signals
    from snntd3_jax.imu.lsl import StreamQuery, configure, resolve
    from snntd3_jax.policy.loader import load_policy

    pylsl = configure("machine")
    name = f"{NAME}-{os.getpid()}"
    policy = load_policy(checkpoint).numpy_policy()
    holds = holds_for(minutes)
    cmd = [sys.executable, "-m", "snntd3_jax.imu.stream", "synthetic", "--seed", str(seed), "--holds", str(holds),
           "--name", name, "--wait", "120"]  # fmt: skip
    load_before = os.getloadavg()
    sender = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        if not resolve(StreamQuery("name", name), 120.0):
            raise RuntimeError(f"the sender did not start: {sender.stderr.read().decode()[-300:]}")
        lines: list[str] = []
        with stop_on_signals(StopFlag()) as stop:
            config = LiveConfig(StreamQuery("name", name), timeout_s=2.0, status=False)
            live = follow_stream(policy, config, stop, say=lines.append)
    finally:
        try:
            sender.wait(timeout=60)
        except subprocess.TimeoutExpired:
            sender.kill()
    load_after = os.getloadavg()
    rec, _ = synthetic_recording(seed=seed, n_holds=holds)
    stream = imu_targets(rec)
    tic = time.perf_counter()
    offline = replay(policy, stream.t, stream.targets, stream.holds)
    replay_s = time.perf_counter() - tic
    figures = {k: v for k, v in live.live.items() if k not in ("notes",)}
    tracking = {"live_mm": live.replay.tracking_error_mm_median, "file_mm": offline.tracking_error_mm_median}
    tracking["difference_mm"] = abs(tracking["live_mm"] - tracking["file_mm"])
    return {
        "minutes": minutes, "seed": seed, "holds": holds, "checkpoint": str(checkpoint),
        "stream_s": float(rec.duration_s), "steps_live": live.replay.steps, "steps_file": offline.steps,
        "live": figures, "notes": live.live["notes"], "tracking": tracking, "file_replay_s": replay_s,
        "success_rate": {"live": live.replay.success_rate, "file": offline.success_rate},
        "checks": _checks(figures, tracking, (live.replay.steps, offline.steps)), "targets": TARGETS,
        "host": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_before": load_before, "load_after": load_after,
                 "python": platform.python_version(), "pylsl": getattr(pylsl, "__version__", "?"),
                 "liblsl": pylsl.library_version()},
    }  # fmt: skip


def _checks(live: dict, tracking: dict, steps: tuple[int, int]) -> dict:
    tol = TARGETS["real_time_factor_tolerance"]
    return {
        "whole_stream": steps[0] == steps[1],  # live, every control step the file replay takes
        "latency_p50": live.get("latency_ms_p50", math.inf) <= TARGETS["latency_ms_p50"],
        "latency_p99": live.get("latency_ms_p99", math.inf) <= TARGETS["latency_ms_p99"],
        "real_time_factor": abs(live.get("real_time_factor", math.inf) - 1.0) <= tol,
        "tracking": tracking["difference_mm"] <= TARGETS["tracking_mm"],
    }


def render_markdown(data: dict) -> str:
    """The live figures against their targets, and the tracking result live and from the file."""
    live, tr, ok = data["live"], data["tracking"], data["checks"]
    mark = lambda passed: "yes" if passed else "**no**"  # noqa: E731
    rows = [
        ["latency, pull to action: median", fixed(live.get("latency_ms_p50"), ".3f", " ms"), "<= 1 ms", mark(ok["latency_p50"])],
        ["latency, pull to action: p99", fixed(live.get("latency_ms_p99"), ".3f", " ms"), "<= 5 ms", mark(ok["latency_p99"])],
        ["latency: max", fixed(live.get("latency_ms_max"), ".2f", " ms"), None, None],
        ["age, sender's stamp to action: median / p99",
         f"{live.get('age_ms_p50', math.nan):.3f} / {live.get('age_ms_p99', math.nan):.3f} ms", None, None],
        ["processing, pull to the sample's last step: median", fixed(live.get("processing_ms_p50"), ".3f", " ms"), None, None],
        ["real-time factor", fixed(live.get("real_time_factor"), ".5f"), "1.00 +- 0.01", mark(ok["real_time_factor"])],
        ["lag drift, last tenth vs first", fixed(live.get("lag_drift_ms"), ".2f", " ms"), None, None],
        ["control steps, live / file", f"{data['steps_live']:,} / {data['steps_file']:,}", "equal",
         mark(ok.get("whole_stream", data["steps_live"] == data["steps_file"]))],
        ["tracking error median, live / file", f"{tr['live_mm']:.4f} / {tr['file_mm']:.4f} mm",
         f"within {TARGETS['tracking_mm']:g} mm", mark(ok["tracking"])],
    ]  # fmt: skip
    table = markdown_table(["figure", "measured", "target", "met"], rows, "lrrl")
    host = data["host"]
    note = (f"{data['stream_s'] / 60:.1f} minutes of a synthetic 50 Hz stream (seed {data['seed']}, {data['holds']} holds), "
            f"{live.get('timed_samples', 0):,} samples timed, {data['steps_live']:,} control steps; sender and follower "
            f"on one host over the loopback ({host['cpus']} CPUs, load average {host['load_before'][0]:.1f} before and "
            f"{host['load_after'][0]:.1f} after; pylsl {host['pylsl']}, liblsl {host['liblsl']})")  # fmt: skip
    return f"{table}\n\n{note}."


def main(argv: Sequence[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=10.0, help="length of the stream, minutes of real time (10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic recording (0)")
    p.add_argument("--checkpoint", type=Path, default=ROOT / "checkpoints" / "reacher3d_snn")
    p.add_argument("--json", type=str, default=None, help="write the results here")
    args = p.parse_args(argv)
    if not args.minutes > 0:
        p.error("--minutes must be positive")
    import importlib.util

    if importlib.util.find_spec("pylsl") is None:
        p.exit(2, 'error: this benchmark needs pylsl: pip install -e ".[live]"\n')
    result = measure(args.minutes, args.seed, args.checkpoint)
    show_and_save(result, render_markdown, args.json)
    return result


if __name__ == "__main__":
    main()
