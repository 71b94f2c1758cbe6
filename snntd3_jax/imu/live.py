"""Following a live arm: the trained actor drives classic MuJoCo in real time from an LSL stream.

The loop pulls each sample as it arrives and takes it through the file pipeline's pieces in
their incremental forms: the channel layout (``channels``), units (``io.choose_units`` on
the first ``PROBE_S`` of stream), a uniform clock (``online.UniformClock``), calibration on
the first still window, fusion and mapping (``online.OnlineTargets``), and the arm
(``replay.ClosedLoop``). Time is the stream's: one control step per 10 ms of stream time,
run as soon as the sample that decides its target has arrived (a uniform sample's target
holds until the next one, so both control steps of a 50 Hz sample run at its arrival).
Until the calibration window is complete the arm waits; then the buffered seconds are
simulated at once and from there on each sample is followed as it comes, so the record
covers the stream from its first sample, as a replay of the same recording does.

What is measured, per sample that moved the arm:

- latency: from the moment the sample was pulled from the inlet to the moment the action
  that answers it went to the actuators: the first action computed from an observation
  that shows the sample's target (at 50 Hz the second of the sample's two control steps);
  where a sample triggers one step only, to the end of that step;
- processing: from the pull to the end of all the control steps the sample triggered;
- age: from the sample's timestamp (on LSL's ``local_clock``, corrected by the inlet's clock
  offset) to the action, which adds the sender's and the transport's delay;
- real-time factor: stream time advanced per wall time elapsed while following, and the
  drift of the lag between stream time and arrival (last tenth against first tenth).

Bad streams end in one line each: a stream that never appears, is not an IMU stream, has
the wrong channels or units; or are bridged and reported: NaN samples, gaps, samples out of
order, a stream that stalls or whose outlet closes and comes back within the timeout.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from envs import task
from snntd3_jax.imu.channels import STREAM_DEFAULTS, layout_from_channels
from snntd3_jax.imu.holds import HoldCounter
from snntd3_jax.imu.io import CsvOptions, choose_units
from snntd3_jax.imu.lsl import StreamNotFound, StreamQuery, StreamWatch, configure, find_stream, read_channels
from snntd3_jax.imu.mapping import DEFAULT_RADIUS
from snntd3_jax.imu.online import OnlineTargets, StreamStop, UniformClock
from snntd3_jax.imu.pipeline import ImuTargets
from snntd3_jax.imu.recording import GRAVITY, ImuFormatError, Limits
from snntd3_jax.imu.replay import ClosedLoop, ReplayResult, check_control_dt, open_env

POLL_S = 0.1  # s, the longest a pull waits before the loop looks at the clock and the stop flag
STALL_NOTE_S = 1.0  # s without a sample before the status says the stream stalled
PROBE_S = 1.0  # s of stream the units are detected on
STATUS_S = 1.0  # s between status lines
CATCH_UP_ROWS = 5  # a sample completing more uniform samples than this is a catch-up, not timed


@dataclass(frozen=True)
class LiveConfig:
    """How to find and follow the stream (the evaluate.py options of a live run)."""

    query: StreamQuery
    timeout_s: float = 5.0  # to find the stream, for a silent stream, for a closed outlet to come back
    method: str = "kalman"
    calibration: str = "auto"
    radius: float = DEFAULT_RADIUS
    columns: tuple[str, ...] | None = None  # roles per channel, instead of the metadata
    units: CsvOptions = CsvOptions()  # gyro_unit, acc_unit, quat_order ("auto": metadata, else detected)
    scope: str = "machine"
    view: str | None = None  # "window" or "video"
    view_path: str | None = None  # the view's video
    video_path: str | None = None  # a plain video, as a file replay's --video
    status: bool = True  # a status line every STATUS_S


@dataclass(frozen=True, eq=False)
class LiveResult:
    """What a live run gives: the targets and replay of what was received, and the live figures."""

    stream: ImuTargets
    replay: ReplayResult
    live: dict  # JSON-ready: the stream, why it stopped, what was bridged, latency, real-time factor
    layout: str  # the channels and units used, one line


class StopFlag:
    """Why the loop should stop (None while it should not); set from signal handlers."""

    def __init__(self):
        self.reason: str | None = None

    def set(self, reason: str) -> None:
        if self.reason is None:
            self.reason = reason


@contextmanager
def stop_on_signals(stop: StopFlag):
    """Ctrl-C and SIGTERM set ``stop`` instead of raising, so the loop ends where results are whole."""
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, lambda *_: stop.set("interrupted (Ctrl-C)"))
    signal.signal(signal.SIGTERM, lambda *_: stop.set("terminated (SIGTERM)"))
    try:
        yield stop
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


@dataclass
class Timing:
    """Per timed sample: arrival (s, perf_counter), latency, processing and age (ms), stream time (s)."""

    arrival: list = field(default_factory=list)
    latency_ms: list = field(default_factory=list)
    processing_ms: list = field(default_factory=list)
    age_ms: list = field(default_factory=list)
    stream_t: list = field(default_factory=list)

    def add(self, arrival: float, applied: float, done: float, age_s: float, stream_t: float) -> None:
        self.arrival.append(arrival)
        self.latency_ms.append(1e3 * (applied - arrival))
        self.processing_ms.append(1e3 * (done - arrival))
        self.age_ms.append(1e3 * age_s)
        self.stream_t.append(stream_t)

    def summary(self) -> dict:
        """Percentiles of latency, processing and age (ms), the real-time factor and the lag's drift (ms)."""
        if len(self.arrival) < 2:
            return {"timed_samples": len(self.arrival)}
        out = {"timed_samples": len(self.arrival)}
        for name in ("latency_ms", "processing_ms", "age_ms"):
            x = np.asarray(getattr(self, name))
            out.update({f"{name}_p50": float(np.median(x)), f"{name}_p99": float(np.percentile(x, 99)), f"{name}_max": float(x.max())})
        wall, st = np.asarray(self.arrival), np.asarray(self.stream_t)
        lag = 1e3 * (wall - st)
        tenth = max(1, len(lag) // 10)
        out.update({
            "followed_s": float(st[-1] - st[0]), "wall_s": float(wall[-1] - wall[0]),
            "real_time_factor": float((st[-1] - st[0]) / (wall[-1] - wall[0])) if wall[-1] > wall[0] else math.nan,
            "lag_drift_ms": float(np.median(lag[-tenth:]) - np.median(lag[:tenth])),
        })  # fmt: skip
        return out


class LiveFollower:
    """One live run (see the module docstring): ``run(stop)`` follows until the stream ends or ``stop``."""

    def __init__(self, policy, config: LiveConfig, *, say=print):
        self.policy, self.config, self.say = policy, config, say
        self.pylsl = configure(config.scope)
        self.clock = self.pylsl.local_clock
        self.inlet = self.layout = self.units = self.uniform = self.targets = self.loop = self.holds = None
        self.env = open_env(task.SUCCESS_RADIUS)
        self.control_dt = check_control_dt(self.env, task.CONTROL_DT)
        self.views = []
        self.probe: list = []
        self.queue: deque = deque()  # (sample, stamp, arrival on perf_counter, arrival on local_clock), pulled, not yet followed
        self.timing = Timing()
        self.notes: list[str] = []
        self.info = {}
        self.offset = 0.0  # s: what turns the sender's timestamps into our clock's
        self.reconnects, self._uid = 0, ""  # the uid: of the outlet followed
        self._status_at, self._status_count, self._status_lat = 0.0, 0, []
        self._caught_up = False  # the calibration's backlog is followed: samples are timed
        self._last_row, self._rows = None, 0  # the last uniform sample followed, and how many were counted for holds
        self._pending: list = []  # uniform samples followed, not yet counted for holds nor sent to the views

    # -- the stream ----------------------------------------------------------------------
    def connect(self) -> None:
        """Finds the stream and opens an inlet; StreamNotFound or ImuFormatError (one line) if it cannot be followed."""
        info, note = find_stream(self.config.query, self.config.timeout_s)
        if note:
            self.notes.append(note)
        try:
            full = self._open(info)
        except (self.pylsl.util.LostError, TimeoutError):
            raise StreamNotFound(str(self.config.query), "the stream was announced but could not be opened (it closed?)") from None
        source = str(self.config.query)
        if full.channel_format() == self.pylsl.cf_string:
            raise ImuFormatError(source, f"stream of type {full.type() or '(none)'} carries text (a marker stream?), not IMU samples")
        self.layout = layout_from_channels(source, full.channel_count(), read_channels(full), self.config.columns, full.type())
        self.info = {"name": full.name(), "type": full.type(), "source_id": full.source_id(), "hostname": full.hostname(),
                     "channels": full.channel_count(), "nominal_rate_hz": full.nominal_srate()}  # fmt: skip
        self.say(f"following {full.name()!r} (type {full.type()}, {full.channel_count()} channels, "
                 f"{full.nominal_srate():g} Hz) from {full.hostname()}; {self.layout.text}")  # fmt: skip

    def _open(self, info):
        """Opens an inlet on ``info``; the stream's full info (with its description)."""
        pylsl = self.pylsl
        inlet = pylsl.StreamInlet(info, max_buflen=60, recover=False, processing_flags=pylsl.proc_none)
        full = inlet.info(timeout=max(self.config.timeout_s, 1.0))
        inlet.open_stream(timeout=max(self.config.timeout_s, 1.0))
        self.inlet, self._uid = inlet, info.uid()
        # the clock offset (for the age figures only) takes a few probes: estimated beside the loop
        threading.Thread(target=self._clock_offset, args=(inlet,), daemon=True).start()
        return full

    def _clock_offset(self, inlet) -> None:
        try:
            self.offset = inlet.time_correction(timeout=5.0)
        except Exception:  # noqa: BLE001 - a timeout or a lost stream: the age figures then assume one clock
            pass

    def _reconnect(self, stop: StopFlag) -> bool:
        """After the outlet closed: waits up to the timeout for the stream to come back; whether it did."""
        t = self._last_row[0] if self._last_row else 0.0
        self.say(f"stream lost at t={t:.2f} s (its outlet closed); waiting up to {self.config.timeout_s:g} s for it to come back")
        query = StreamQuery("source_id", self.info["source_id"]) if self.info.get("source_id") else self.config.query
        lost, deadline = time.monotonic(), time.monotonic() + self.config.timeout_s
        with StreamWatch(query) as watch:  # one resolver for the whole wait: discovery takes its time
            while stop.reason is None and time.monotonic() < deadline:
                found = watch.seen(skip_uids=(self._uid,))
                if not found:
                    time.sleep(0.05)
                    continue
                if found[0].channel_count() != self.info["channels"]:
                    raise StreamStop(str(self.config.query), f"came back with {found[0].channel_count()} channels instead of {self.info['channels']}")
                try:
                    self._open(found[0])
                except (self.pylsl.util.LostError, TimeoutError):  # the closing outlet, still announced
                    time.sleep(0.1)
                    continue
                self.reconnects += 1
                self.notes.append(f"the stream's outlet closed at t={t:.2f} s and came back after {time.monotonic() - lost:.1f} s")
                self.say(self.notes[-1])
                return True
        stop.set("the stream ended (its outlet closed)")
        return False

    def _pull(self):
        """(sample, stamp, arrival) of the next sample, or None after POLL_S without one.

        Whatever else the inlet holds is moved into our own queue at once: liblsl drops an
        inlet's buffered samples when the outlet closes, and a stream sent faster than it is
        followed would lose its end. The arrival of a queued sample is when it was pulled.
        """
        if not self.queue:
            sample, stamp = self.inlet.pull_sample(timeout=POLL_S)
            if sample is None:
                return None
            self.queue.append((sample, stamp, time.perf_counter(), self.clock()))
        samples, stamps = self.inlet.pull_chunk(timeout=0.0)
        if samples:
            now, lsl_now = time.perf_counter(), self.clock()
            self.queue.extend((v, s, now, lsl_now) for v, s in zip(samples, stamps))
        fresh = len(self.queue) == 1  # nothing else waited: the follower keeps up with the stream
        return (*self.queue.popleft(), fresh)

    def run(self, stop: StopFlag) -> None:
        """Pulls and follows samples until the stream ends, stalls past the timeout, fails, or ``stop`` is set."""
        last, stalled = time.monotonic(), False
        while stop.reason is None:
            try:
                pulled = self._pull()
            except self.pylsl.util.LostError:
                while self.queue and stop.reason is None:  # what arrived before the outlet closed
                    self._follow(*self.queue.popleft(), False, stop)
                if stop.reason is not None or not self._reconnect(stop):
                    break
                last = time.monotonic()
                continue
            if pulled is None:
                idle = time.monotonic() - last
                if idle >= self.config.timeout_s:
                    stop.set(f"no sample for {self.config.timeout_s:g} s")
                elif idle >= STALL_NOTE_S and not stalled:
                    self.say(f"no sample for {STALL_NOTE_S:g} s: the stream stalled")
                    stalled = True
                continue
            if stalled:
                self.notes.append(f"the stream stalled for {time.monotonic() - last:.1f} s and resumed")
                self.say(self.notes[-1])
                stalled = False
            last = time.monotonic()
            self._follow(*pulled, stop)

    def _follow(self, sample, stamp: float, arrival: float, lsl_arrival: float, fresh: bool, stop: StopFlag) -> None:
        try:
            self._on_sample(sample, stamp, arrival, lsl_arrival, fresh)
        except ImuFormatError as err:
            stop.set(err.problem)
        except (ValueError, ArithmeticError, IndexError) as err:  # a defect we did not foresee: stop, keep the results
            reason = " ".join(str(err).split())[:160] or type(err).__name__
            stop.set(f"stopped by a sample that could not be used ({type(err).__name__}: {reason})")
        if self.config.status and arrival - self._status_at >= STATUS_S:
            self._status(arrival)

    # -- one sample ----------------------------------------------------------------------
    def _on_sample(self, sample, stamp: float, arrival: float, lsl_arrival: float, fresh: bool) -> None:
        if self.units is None:
            self.probe.append((stamp, sample))
            if stamp - self.probe[0][0] >= PROBE_S:
                self._start()
            return
        self._status_count += 1
        before = self.loop.steps if self.loop is not None else 0
        # timed from the first sample after the calibration that found no backlog waiting
        self._caught_up = self._caught_up or (fresh and self.targets.calibrated)
        rows = self._feed(stamp, sample)
        if self.loop is None:
            return
        steps = self.loop.steps - before
        if steps and self._caught_up and rows <= CATCH_UP_ROWS:
            done = time.perf_counter()
            # the first action from an observation showing the new target: the second step's
            applied = self.loop.applied_at[before + 1] if steps >= 2 else done
            age = lsl_arrival + (applied - arrival) - (stamp + self.offset)
            self.timing.add(arrival, applied, done, age, self._last_row[0])
            self._status_lat.append(1e3 * (applied - arrival))
        self._bookkeep()
        self.loop.prepare()  # the next step's action and physics, before its sample comes

    def _start(self) -> None:
        """Chooses the units and the clock's rate from the probe, then feeds the probe through."""
        stamps = np.array([s for s, _ in self.probe])
        split = [self.layout.split(v) for _, v in self.probe]
        cols = {"t": stamps - stamps[0], "g": np.array([g for g, _, _ in split]), "a": np.array([a for _, a, _ in split])}
        if self.layout.quat is not None:
            cols["q"] = np.array([q for _, _, q in split])
        self.units = choose_units(cols, {"t": "s", **self.layout.hints}, self.config.units, STREAM_DEFAULTS, self.layout.quat_named)
        self._read = self.layout.reader(self.units)
        _, _, acc_si, _ = self.units.apply(cols["t"], cols["g"], cols["a"])
        norm = float(np.nanmedian(np.linalg.norm(acc_si, axis=1)))
        if not 0.5 * GRAVITY < norm < 2.0 * GRAVITY:
            raise StreamStop(str(self.config.query), f"median accelerometer magnitude is {norm:.3g} m/s^2, not near 9.81: "
                             "wrong units (see --imu-acc-unit)")  # fmt: skip
        rate = self.info.get("nominal_rate_hz") or 0.0
        if not rate > 0:  # an irregular stream: its mean rate, snapped to a whole number within 1 %
            rate = (len(stamps) - 1) / max(stamps[-1] - stamps[0], 1e-9)
            rate = float(round(rate)) if abs(rate - round(rate)) < 0.01 * rate else rate
        self.uniform = UniformClock(rate, max_bridge_s=self.config.timeout_s)
        c = self.config
        self.targets = OnlineTargets(rate, method=c.method, calibration=c.calibration, radius=c.radius, source=str(c.query))
        self.say(f"{self.units.text}; uniform clock at {rate:g} Hz; calibrating ({c.calibration})")
        probe, self.probe = self.probe, []
        for stamp, sample in probe:
            self._feed(stamp, sample)

    def _feed(self, stamp: float, sample) -> int:
        """Takes one raw sample through clock, targets and arm; the number of uniform samples it completed."""
        gyr, acc, quat = self._read(sample)
        if max(abs(gyr[0]), abs(gyr[1]), abs(gyr[2])) > Limits().max_gyr:  # (NaN compares False: bridged later)
            raise StreamStop(str(self.config.query), f"gyroscope reads {max(abs(v) for v in gyr):.4g} rad/s, above "
                             f"{Limits().max_gyr:g}: wrong units (see --imu-gyro-unit)")  # fmt: skip
        uniform = self.uniform.push(stamp, gyr, acc, quat)
        for row in uniform:
            for target_row in self.targets.push(*row):
                self._on_row(target_row)
        return len(uniform)

    def _on_row(self, row) -> None:
        """Runs the control steps whose target is this uniform sample's (zero-order hold to the next)."""
        t, quat, target = row
        if self.loop is None:
            self.loop = ClosedLoop(self.policy, self.env, t, target, control_dt=self.control_dt)
            cal = self.targets.calibration
            self.holds = HoldCounter(self.uniform.rate_hz, gyro_bias=cal.gyro_bias, after_s=cal.rest_end_s)
            self.say(cal.description)
            self._open_views()
        while self.loop.instant(self.loop.steps + 1) + 1e-9 < t + self.uniform.period:
            if not self.loop.step(target):
                raise StreamStop(str(self.config.query), self.loop.notes[-1])
        self._last_row = row
        self._pending.append((t, quat, target, self.env.unwrapped.data.qpos.copy(), self.loop.fingertips[-1]))

    def _bookkeep(self) -> None:
        """The hold count and the views, after the latency-critical part of a sample."""
        for t, quat, target, qpos, tip in self._pending:
            self.holds.update(t, self.targets.gyr[self._rows])
            self._rows += 1
            for view in self.views:
                view.update(t, qpos, target, quat, tip)
        self._pending.clear()

    def _open_views(self) -> None:
        from snntd3_jax.imu.view import View

        if self.config.view is not None:
            self.views.append(View(self.config.view, self.config.view_path))
        if self.config.video_path is not None:
            self.views.append(View("video", self.config.video_path, fps=25.0, size=(320, 240), plain=True))

    def _status(self, now: float) -> None:
        elapsed = now - self._status_at if self._status_at else STATUS_S
        rate = self._status_count / elapsed
        self._status_at, self._status_count = now, 0
        if self.targets is None or not self.targets.calibrated:
            got = self.targets.t[-1] if self.targets and self.targets.t else (self.probe[-1][0] - self.probe[0][0] if self.probe else 0.0)
            self.say(f"calibrating: {got:5.1f} s of stream, hold the arm still")
            return
        lat, self._status_lat = self._status_lat, []
        t, _, target = self._last_row
        distance = 1e3 * float(np.linalg.norm(target - self.env.unwrapped.fingertip()))
        latency = f"latency {np.median(lat):.2f} ms (max {max(lat):.2f})" if lat else "latency -"
        self.say(f"t {t:7.1f} s  {rate:5.1f} Hz  {latency}  distance {distance:6.1f} mm  holds {self.holds.holds}")

    # -- the end -------------------------------------------------------------------------
    def finish(self, stop_reason: str) -> LiveResult:
        """The results of what was received (ImuFormatError if it was too little to follow)."""
        source = str(self.config.query)
        if self.units is None and self.probe:
            self._start()  # a stream shorter than the probe
        if self.targets is None:
            raise ImuFormatError(source, f"no usable sample received ({stop_reason})")
        for row in self.targets.flush():
            self._on_row(row)
        self._bookkeep()
        stream = self.targets.result()
        saved, notes = None, []
        for view in self.views:
            path, note = view.close()
            if view.mode == "video" and self.config.video_path is not None and str(path or "") == str(self.config.video_path):
                saved = path
            if note:
                notes.append(f"view: {note}")
        replay = self.loop.result(stream.holds, success_radius=task.SUCCESS_RADIUS,
                                  held_window_s=task.HOLD_STEPS * task.CONTROL_DT, until=stream.t[-1], video_path=saved)  # fmt: skip
        live = {"stream": self.info, "stop_reason": stop_reason, "reconnections": self.reconnects,
                "counts": self.uniform.counts.__dict__.copy(), **self.timing.summary(),
                "notes": self.notes + self.uniform.counts.notes() + notes}  # fmt: skip
        return LiveResult(stream=stream, replay=replay, live=live, layout=f"{self.layout.text}; {self.units.text}")

    def close(self) -> None:
        for view in self.views:
            if view.proc.poll() is None:
                view.close(timeout_s=5.0)
        self.env.close()


def follow_stream(policy, config: LiveConfig, stop: StopFlag, *, say=print) -> LiveResult:
    """Finds the stream, follows it until it ends or ``stop`` is set; the LiveResult.

    Raises StreamNotFound, LslUnavailable or ImuFormatError (one line each) when there is
    nothing to report; a problem after the calibration stops the run with the results so far.
    """
    follower = LiveFollower(policy, config, say=say)
    try:
        follower.connect()
        follower.run(stop)
        return follower.finish(stop.reason or "the stream ended")
    finally:
        follower.close()

