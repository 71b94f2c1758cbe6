"""Replay of an IMU target stream on classic MuJoCo under any policy.

The target follows the IMU stream by zero-order hold (it changes at the IMU rate); the
policy acts every ``control_dt`` (0.01 s, the arm's control period) on ``envs.Reacher3DEnv``.
Before each step the target of the coming control instant is set, so the observation the
step returns, and the policy's next input, already shows it: no control step of staleness.

A trial is a hold of the human arm, [start, end] in s. Per trial:

- **reached**: the fingertip is within ``success_radius`` of the current target at some
  control step of the hold (the paper's success criterion, Park et al. 2025);
- **held**: it is within the radius at every step of the last ``held_window_s`` of the
  hold (the whole hold if shorter), the stricter figure.

Policy execution time is measured around each call with ``time.perf_counter``; the first
call (where a jitted policy compiles) is reported apart and left out of the statistics.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from envs import task


@dataclass(frozen=True)
class TrialResult:
    """One hold of the human arm."""

    index: int
    start_s: float
    end_s: float
    reached: bool  # within the radius at some step of the hold
    held: bool  # within the radius over the last held_window_s of the hold
    reach_time_s: float  # from the hold's start to the first step within the radius (NaN if never)
    min_error_mm: float
    final_error_mm: float  # at the hold's last step
    mean_error_mm: float


@dataclass(frozen=True, eq=False)
class ReplaySeries:
    """Time series of a replay, one row per control instant."""

    t: np.ndarray  # (S,) s, on the clock of the target stream
    target: np.ndarray  # (S, 3) m
    fingertip: np.ndarray  # (S, 3) m
    error: np.ndarray  # (S,) m, fingertip to target
    trial: np.ndarray  # (S,) int, index of the trial the step belongs to, -1 outside holds


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """What a replay measured; ``summary()`` gives the scalar figures as a dict."""

    trials: int
    success_rate: float  # fraction of trials reached
    held_rate: float  # fraction of trials held
    tracking_error_mm_median: float  # over all control steps
    tracking_error_mm_p95: float
    hold_tracking_error_mm_median: float  # over the steps inside holds
    hold_tracking_error_mm_p95: float
    exec_time_ms_median: float  # policy call, excluding the first
    exec_time_ms_p95: float
    first_call_ms: float
    steps: int
    success_radius_m: float
    per_trial: tuple[TrialResult, ...]
    series: ReplaySeries
    exec_time_ms: np.ndarray  # (steps,) every policy call, ms
    video_path: str | None = None
    warnings: tuple[str, ...] = ()

    def summary(self) -> dict:
        """The scalar figures, JSON-ready."""
        keys = (
            "trials",
            "success_rate",
            "held_rate",
            "tracking_error_mm_median",
            "tracking_error_mm_p95",
            "hold_tracking_error_mm_median",
            "hold_tracking_error_mm_p95",
            "exec_time_ms_median",
            "exec_time_ms_p95",
            "first_call_ms",
            "steps",
            "success_radius_m",
            "video_path",
        )
        out = {k: getattr(self, k) for k in keys}
        out["warnings"] = list(self.warnings)
        return out


def default_start_qpos(target) -> np.ndarray:
    """A collision-free start pose (3,) facing ``target``: upper arm raised, elbow straight."""
    d = np.asarray(target, dtype=float) - np.asarray(task.SHOULDER)
    return np.array([np.arctan2(d[1], d[0]), -0.7, 0.0])


def zero_order_hold(times, values, at):
    """values (M, ...) sampled at increasing ``times`` (M,), held constant, read at ``at`` (S,)."""
    idx = np.searchsorted(np.asarray(times), np.asarray(at) + 1e-9, side="right") - 1
    return np.asarray(values)[np.clip(idx, 0, len(times) - 1)]


def _stats(x):
    if len(x) == 0:
        return float("nan"), float("nan")
    return float(np.median(x)), float(np.percentile(x, 95))


def _trials(series: ReplaySeries, holds, radius, held_window_s):
    rows = []
    for i, (start, end) in enumerate(np.asarray(holds, dtype=float).reshape(-1, 2)):
        inside = np.flatnonzero(series.trial == i)
        if len(inside) == 0:
            continue
        err = series.error[inside]
        within = err < radius
        last = inside[series.t[inside] >= end - held_window_s - 1e-9]
        reached = bool(np.any(within))
        rows.append(
            TrialResult(
                index=i,
                start_s=float(start),
                end_s=float(end),
                reached=reached,
                held=bool(np.all(series.error[last] < radius)),
                reach_time_s=float(series.t[inside][np.argmax(within)] - start) if reached else float("nan"),
                min_error_mm=1e3 * float(err.min()),
                final_error_mm=1e3 * float(err[-1]),
                mean_error_mm=1e3 * float(err.mean()),
            )
        )
    return tuple(rows)


def open_env(success_radius: float = task.SUCCESS_RADIUS, video_path=None, video_size: tuple[int, int] = (320, 240)):
    """A ``Reacher3DEnv`` for a replay: no episode limit (the replay decides when to stop), and
    offscreen rendering when a video is wanted (MUJOCO_GL=egl is set if unset)."""
    if video_path is not None:
        os.environ.setdefault("MUJOCO_GL", "egl")
    from envs.classic import Reacher3DEnv

    return Reacher3DEnv(
        episode_length=2**31 - 1,
        success_radius=success_radius,
        render_mode="rgb_array" if video_path is not None else None,
        width=video_size[0],
        height=video_size[1],
    )


class ClosedLoop:
    """The arm under a policy on classic MuJoCo, one control step at a time, recording the series a replay reports.

    Starts at rest at ``start_qpos`` (default ``default_start_qpos``) with ``target0`` at the
    stream time ``t0`` (s). Each ``step(target)`` calls the policy on the current observation,
    moves the target to ``target`` (the target of the coming control instant, so the next
    observation already shows it), steps MuJoCo once (``control_dt`` s) and records the
    fingertip. With ``video_path`` a frame is rendered every 1/video_fps s.
    """

    def __init__(self, policy, env, t0: float, target0, *, control_dt: float, start_qpos=None, video_path=None,
                 video_fps: float = 25.0):  # fmt: skip
        self.policy, self.env, self.base = policy, env, env.unwrapped
        self.t0, self.control_dt = float(t0), float(control_dt)
        self.notes: list[str] = []
        self.diverged = False
        self.writer, self.frame_every = None, max(1, round(1.0 / (video_fps * control_dt)))
        if video_path is not None:
            if getattr(self.base, "render_mode", None) != "rgb_array":
                self.notes.append("video not written: the environment was not made with render_mode='rgb_array'")
            else:
                from snntd3_jax.imu.video import open_video

                self.writer = open_video(video_path, fps=1.0 / (self.frame_every * control_dt))
                if self.writer.note:
                    self.notes.append(self.writer.note)
        target0 = np.asarray(target0, dtype=float)
        qpos0 = default_start_qpos(target0) if start_qpos is None else np.asarray(start_qpos, dtype=float)
        self.obs = self.base.reset_to(qpos0, np.zeros(3), target0)
        self.targets, self.fingertips, self.exec_ms = [target0], [self.base.fingertip()], []
        self.applied_at: list[float] = []  # time.perf_counter() when each step's action went to the actuators
        self._prepared = False  # the coming step's action is applied and its physics done
        self._grab()

    @property
    def steps(self) -> int:
        """Control steps taken (a prepared step counts once its target is set)."""
        return len(self.exec_ms) - self._prepared

    def instant(self, k: int) -> float:
        """Stream time (s) of control instant k (0 is the start)."""
        return self.t0 + self.control_dt * k

    def _grab(self):
        if self.writer is None:
            return
        try:
            self.writer.append(self.base.render())
        except Exception as err:  # noqa: BLE001 - no GL context, full disk, ...
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            self.notes.append(f"video stopped: {reason}")
            self.writer = None

    def prepare(self) -> None:
        """The coming step's action and physics, ahead of its target: neither depends on it (the
        target is a mocap body without contacts), so a live run can have them ready before the
        sample that sets the target arrives. ``step`` does this itself when it was not done."""
        if self._prepared or self.diverged:
            return
        tic = time.perf_counter()
        action = self.policy(self.obs)
        toc = time.perf_counter()
        self.exec_ms.append(1e3 * (toc - tic))
        self.applied_at.append(toc)
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"policy returned {action!r} at t={self.instant(self.steps - 1):.3f} s; expected 3 finite numbers")
        self.base.advance(action)
        self._kinematics = self.base.kinematics()  # the observation's costly part does not need the target
        self._prepared = True

    def step(self, target) -> bool:
        """One control step towards ``target`` (3,) m; False once the simulation has diverged (no more steps)."""
        if self.diverged:
            return False
        self.prepare()
        self._prepared = False
        self.base.set_target(target)
        self.obs, tip = self.base.observe(self._kinematics)
        self.targets.append(np.asarray(target, dtype=float))
        self.fingertips.append(tip)
        if self.steps % self.frame_every == 0:
            self._grab()
        data = self.base.data
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            self.notes.append(f"simulation diverged (non-finite state) at t={self.instant(self.steps):.3f} s; replay stopped")
            self.diverged = True
        return not self.diverged

    def close(self):
        """Closes the video; its path (or None)."""
        saved = self.writer.close() if self.writer is not None else None
        self.writer = None
        return saved

    def result(self, holds, *, success_radius: float, held_window_s: float, until: float | None = None,
               video_path=None) -> ReplayResult:  # fmt: skip
        """The ``ReplayResult`` of the steps so far (those up to the stream time ``until`` if given)."""
        n = self.steps + 1
        if until is not None:
            n = min(n, int(np.floor((until - self.t0) / self.control_dt + 1e-9)) + 1)
        t = self.t0 + self.control_dt * np.arange(n)
        return _result(t, np.asarray(self.targets[:n]), np.asarray(self.fingertips[:n]),
                       np.asarray(self.exec_ms[: n - 1]), holds, success_radius, held_window_s, video_path,
                       list(self.notes))  # fmt: skip


def _result(t, target, fingertip, exec_ms, holds, success_radius, held_window_s, saved, notes) -> ReplayResult:
    holds = np.asarray(holds, dtype=float).reshape(-1, 2)
    error = np.linalg.norm(target - fingertip, axis=1)
    trial = np.full(len(t), -1)
    for i, (start, end) in enumerate(holds):
        trial[(t >= start - 1e-9) & (t <= end + 1e-9)] = i
    series = ReplaySeries(t=t, target=target, fingertip=fingertip, error=error, trial=trial)
    per_trial = _trials(series, holds, success_radius, held_window_s)
    if len(per_trial) < len(holds):
        notes.append(f"{len(holds) - len(per_trial)} hold(s) outside the replayed time were skipped")

    all_med, all_p95 = _stats(1e3 * error)
    hold_med, hold_p95 = _stats(1e3 * error[trial >= 0])
    timed = exec_ms[1:] if len(exec_ms) > 1 else exec_ms
    ex_med, ex_p95 = _stats(timed)
    n_trials = len(per_trial)
    return ReplayResult(
        trials=n_trials,
        success_rate=float(np.mean([r.reached for r in per_trial])) if n_trials else float("nan"),
        held_rate=float(np.mean([r.held for r in per_trial])) if n_trials else float("nan"),
        tracking_error_mm_median=all_med,
        tracking_error_mm_p95=all_p95,
        hold_tracking_error_mm_median=hold_med,
        hold_tracking_error_mm_p95=hold_p95,
        exec_time_ms_median=ex_med,
        exec_time_ms_p95=ex_p95,
        first_call_ms=float(exec_ms[0]) if len(exec_ms) else float("nan"),
        steps=len(exec_ms),
        success_radius_m=float(success_radius),
        per_trial=per_trial,
        series=series,
        exec_time_ms=exec_ms,
        video_path=None if saved is None else str(saved),
        warnings=tuple(notes),
    )


def replay(
    policy: Callable[[np.ndarray], np.ndarray],
    targets_t,
    targets_xyz,
    holds,
    env=None,
    *,
    control_dt: float | None = task.CONTROL_DT,
    success_radius: float = task.SUCCESS_RADIUS,
    held_window_s: float = task.HOLD_STEPS * task.CONTROL_DT,
    start_qpos=None,
    video_path=None,
    video_fps: float = 25.0,
    video_size: tuple[int, int] = (320, 240),
) -> ReplayResult:
    """Runs ``policy`` against the target stream on classic MuJoCo; returns a ``ReplayResult``.

    policy: obs (18,) float32 -> action (3,) in [-1, 1]. targets_t (M,) s, increasing;
    targets_xyz (M, 3) m; holds (K, 2) [start, end] s, the trials. ``env``: a
    ``Reacher3DEnv`` (or a gymnasium wrapper of one); by default one is made with an episode
    long enough for the stream (the time-limit flag is ignored here either way).
    ``control_dt`` must equal the model's timestep (one ``env.step`` is one MuJoCo step);
    None takes it from the model. The replay
    runs from the first to the last target time; the arm starts at rest at ``start_qpos``
    (default ``default_start_qpos``). With ``video_path``, frames are rendered offscreen
    every 1/video_fps s (MUJOCO_GL=egl is set if unset; see ``video.open_video`` for the
    formats); a failure to render is reported in ``warnings``, not raised.
    """
    targets_t = np.asarray(targets_t, dtype=float).reshape(-1)
    targets_xyz = np.asarray(targets_xyz, dtype=float)
    if targets_xyz.shape != (len(targets_t), 3) or len(targets_t) < 2:
        raise ValueError(
            f"need targets_t (M,) and targets_xyz (M, 3) with M >= 2, got {targets_t.shape} and {targets_xyz.shape}"
        )
    if np.any(np.diff(targets_t) <= 0):
        raise ValueError("targets_t must be strictly increasing")

    own_env = env is None
    if own_env:
        env = open_env(success_radius, video_path, video_size)
    try:
        control_dt = check_control_dt(env, control_dt)
        n_steps = int(np.floor((targets_t[-1] - targets_t[0]) / control_dt + 1e-9))
        t = targets_t[0] + control_dt * np.arange(n_steps + 1)
        target = zero_order_hold(targets_t, targets_xyz, t)
        loop = ClosedLoop(policy, env, t[0], target[0], control_dt=control_dt, start_qpos=start_qpos,
                          video_path=video_path, video_fps=video_fps)  # fmt: skip
        try:
            for k in range(n_steps):
                if not loop.step(target[k + 1]):
                    break
        finally:
            saved = loop.close()
    finally:
        if own_env:
            env.close()
    return loop.result(holds, success_radius=success_radius, held_window_s=held_window_s, video_path=saved)


def check_control_dt(env, control_dt: float | None) -> float:
    """The control period (s): the model's timestep, which ``control_dt`` (None: take it) must equal."""
    timestep = float(env.unwrapped.model.opt.timestep)
    if control_dt is None:
        return timestep
    if abs(control_dt - timestep) > 1e-9:
        raise ValueError(f"control_dt={control_dt} s but the environment steps {timestep} s per action")
    return float(control_dt)
