"""A view of a live run: the arm, its target and the IMU's orientation, in a window or a video.

Rendering runs in a process of its own (``python -m snntd3_jax.imu.view``), never in the
follower's: OpenGL calls hold Python's GIL for milliseconds (a software renderer takes 7 ms
for a frame here even without shadows), which would land on the latency of the samples
that arrive meanwhile. The follower sends one fixed-size record per uniform sample through a
pipe it never waits on (a full pipe drops the record), and the view process draws:

- ``window``: MuJoCo's passive viewer (needs a display), with the target's recent path and
  the IMU's orientation drawn into the scene;
- ``video``: offscreen frames at ``fps`` of stream time through ``video.open_video``, the same
  scene plus a strip of the tracking error over the last seconds and the time and error as
  text; with ``plain`` only the arm and target, as a file replay's ``--video`` shows them.

When its input ends, the view process closes the video and prints one JSON line (the path
written, the frames, a note if something fell back or failed).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

RECORD = 14  # float64s per record: t, qpos (3), target (3), quat (4), fingertip (3)
TRAIL = 150  # targets kept for the path drawn (3 s at 50 Hz)
ERROR_WINDOW_S = 10.0  # s of tracking error in the video's strip
IMU_AT = np.array([-0.12, -0.16, 0.16])  # m, where the IMU's orientation is drawn (beside the arm)


def has_display() -> bool:
    """Whether a window can open: an X or Wayland display is named (or the OS has its own)."""
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class View:
    """The follower's side: starts the view process, sends it states, closes it.

    ``mode`` is "window" or "video" (then ``path`` is the video file); ``plain`` leaves the
    drawings out. ``update`` never blocks; ``close`` returns (path written or None, note).
    """

    def __init__(self, mode: str, path=None, *, fps: float = 20.0, size=(480, 360), plain: bool = False):
        cmd = [sys.executable, "-m", "snntd3_jax.imu.view", mode, str(path or ""), "--fps", f"{fps:g}",
               "--size", f"{size[0]}x{size[1]}"] + (["--plain"] if plain else [])  # fmt: skip
        env = dict(os.environ)
        if mode == "video":
            env.setdefault("MUJOCO_GL", "egl")
        self.mode, self.dropped, self.note = mode, 0, ""
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        os.set_blocking(self.proc.stdin.fileno(), False)

    def update(self, t: float, qpos, target, quat, fingertip) -> None:
        """Sends one state (stream time s, joint angles rad, target m, IMU orientation, fingertip m)."""
        if self.proc.stdin is None:
            return
        record = np.concatenate([[t], qpos, target, quat, fingertip]).astype(np.float64).tobytes()
        try:
            os.write(self.proc.stdin.fileno(), record)  # under PIPE_BUF bytes: all or nothing
        except BlockingIOError:
            self.dropped += 1
        except (BrokenPipeError, OSError):
            self.proc.stdin = None
            self.note = "the view process ended early"

    def close(self, timeout_s: float = 60.0):
        """Ends the input, waits for the view to finish its file; (path or None, note)."""
        if self.proc.stdin is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            self.proc.stdin = None
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
        lines = [line for line in out.decode(errors="replace").splitlines() if line.startswith("{")]
        report = json.loads(lines[-1]) if lines else {}
        note = report.get("note") or self.note
        if not lines:
            tail = err.decode(errors="replace").strip().splitlines()
            note = f"the view failed: {tail[-1][:200] if tail else f'exit code {self.proc.returncode}'}"
        if self.dropped:
            note = (note + "; " if note else "") + f"{self.dropped} state(s) dropped while the view was busy"
        return report.get("path"), note


# -- the view process ---------------------------------------------------------------------------
class _Inbox:
    """Records (RECORD float64s each) read from stdin by a thread; ``done`` at the end of the input."""

    def __init__(self, stream):
        self.records: list[np.ndarray] = []  # only appended to (by one thread), so readers need no lock
        self.done = False
        threading.Thread(target=self._read, args=(stream,), daemon=True).start()

    def _read(self, stream):
        size = 8 * RECORD
        buffer = b""
        while chunk := stream.read1(65536) if hasattr(stream, "read1") else stream.read(size):
            buffer += chunk
            n = len(buffer) // size
            if n:
                rows = np.frombuffer(buffer[: n * size], dtype=np.float64).reshape(n, RECORD)
                buffer = buffer[n * size :]
                self.records.extend(rows)
        self.done = True



def _add_geom(scene, kind, size, pos, mat, rgba):
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, kind, np.asarray(size, float), np.asarray(pos, float), np.asarray(mat, float).reshape(9),
                        np.asarray(rgba, np.float32))  # fmt: skip
    scene.ngeom += 1
    return geom


def draw_overlays(scene, history) -> None:
    """Adds the target's recent path and the IMU's orientation (a box with its forearm axis) to ``scene``."""
    import mujoco

    from snntd3_jax.imu import quaternion as Q

    eye = np.eye(3)
    trail = [r[4:7] for r in history[-TRAIL:]]
    for i, (a, b) in enumerate(itertools.pairwise(trail)):
        if np.linalg.norm(b - a) < 1e-6:
            continue
        geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_CAPSULE, [0, 0, 0], [0, 0, 0], eye, [0.3, 0.9, 1.0, 0.15 + 0.85 * i / len(trail)])
        if geom is None:
            return
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.003, a, b)
    if history:
        rot = Q.to_matrix(history[-1][7:11])
        _add_geom(scene, mujoco.mjtGeom.mjGEOM_BOX, [0.03, 0.018, 0.008], IMU_AT, rot, [0.9, 0.9, 0.9, 1.0])
        for axis, rgba in zip(range(3), ([0.9, 0.1, 0.1, 1], [0.1, 0.8, 0.1, 1], [0.1, 0.3, 0.9, 1])):
            geom = _add_geom(scene, mujoco.mjtGeom.mjGEOM_ARROW, [0, 0, 0], [0, 0, 0], eye, rgba)
            if geom is not None:
                mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.008, IMU_AT, IMU_AT + (0.07 if axis == 0 else 0.04) * rot[:, axis])


def draw_error_strip(frame: np.ndarray, history, radius_m: float) -> np.ndarray:
    """``frame`` with the tracking error of the last ERROR_WINDOW_S (mm, 0-50 mm scale) along its bottom and the time and error as text."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image, "RGBA")
    w, h = image.size
    top, bottom = h - 60, h - 4
    draw.rectangle([0, top - 16, w, h], fill=(0, 0, 0, 150))
    t = np.array([r[0] for r in history])
    err = np.array([np.linalg.norm(r[4:7] - r[11:14]) for r in history]) * 1e3
    keep = t >= t[-1] - ERROR_WINDOW_S
    scale = lambda mm: bottom - (bottom - top) * min(mm, 50.0) / 50.0  # noqa: E731
    xs = (t[keep] - (t[-1] - ERROR_WINDOW_S)) / ERROR_WINDOW_S * (w - 1)
    draw.line([(0, scale(1e3 * radius_m)), (w, scale(1e3 * radius_m))], fill=(255, 80, 80, 200), width=1)
    if keep.sum() > 1:
        draw.line(list(zip(xs, [scale(e) for e in err[keep]])), fill=(255, 255, 255, 255), width=1)
    draw.text((4, top - 15), f"t {t[-1]:6.1f} s   error {err[-1]:5.1f} mm   (strip: last {ERROR_WINDOW_S:g} s, 0-50 mm)",
              fill=(255, 255, 255, 255))  # fmt: skip
    return np.asarray(image)


def _arm_state(model, data, record) -> None:
    import mujoco

    data.qpos[:] = record[1:4]
    data.mocap_pos[model.body("target").mocapid[0]] = record[4:7]
    mujoco.mj_forward(model, data)


def run_video(inbox: _Inbox, path: str, fps: float, size, plain: bool) -> dict:
    """Renders frames at ``fps`` of stream time until the input ends; the report."""
    import mujoco

    from envs import task
    from envs.model import load_model

    model = load_model()
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, size[1], size[0])
    writer, partial = _open_partial(Path(path), fps)
    frames, next_t, idx = 0, None, 0
    keep = int(ERROR_WINDOW_S * 200) + TRAIL  # records the drawings may need (up to 200 Hz)
    while True:
        records, n = inbox.records, len(inbox.records)  # only ever appended to: the first n are stable
        if next_t is None and n:
            next_t = records[0][0]
        drew = False
        while n and records[n - 1][0] >= next_t - 1e-9:  # a frame per 1/fps of stream time
            while idx + 1 < n and records[idx + 1][0] <= next_t + 1e-9:
                idx += 1  # the state at the frame's time: the last record at or before it
            history = records[max(0, idx + 1 - keep) : idx + 1]
            _arm_state(model, data, history[-1])
            renderer.update_scene(data, camera="overview")
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                renderer.scene.flags[flag] = 0  # a tenth of the time of a frame on a software renderer
            if not plain:
                draw_overlays(renderer.scene, history)
            frame = renderer.render()
            writer.append(frame if plain else draw_error_strip(frame, history, task.SUCCESS_RADIUS))
            frames += 1
            next_t += 1.0 / fps
            drew = True
        if not drew:
            if inbox.done:
                break
            time.sleep(0.005)
    saved = writer.close()
    if partial is not None:
        os.replace(partial, path)  # a reader never sees half a file
        saved = path
    renderer.close()
    return {"path": str(saved), "frames": frames, "note": writer.note}


def _open_partial(path: Path, fps: float):
    """(writer, partial path or None): a file video goes to a hidden partial file renamed at the end;
    a folder of PNGs (asked for, or the fallback without imageio) is written in place."""
    from snntd3_jax.imu.video import PngFolderWriter, open_video

    partial = path.with_name(f".{path.stem}.partial{path.suffix}")
    writer = open_video(partial, fps=fps) if path.suffix else None
    if isinstance(writer, PngFolderWriter):  # no encoder: take the fallback under the real name
        writer.close()
        try:
            writer.path.rmdir()
        except OSError:
            pass
        writer = None
    if writer is None:
        return open_video(path, fps=fps), None
    return writer, partial


def run_window(inbox: _Inbox, fps: float) -> dict:
    """MuJoCo's passive viewer on the latest state until the input ends or the window closes."""
    import mujoco
    import mujoco.viewer

    from envs.model import load_model

    model = load_model()
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False) as viewer:
        with viewer.lock():  # the scene's own camera, as the videos show it (the mouse can still move it)
            viewer.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            viewer.cam.fixedcamid = model.camera("overview").id
        while viewer.is_running():
            history = inbox.records[-TRAIL:]
            if history:
                with viewer.lock():
                    _arm_state(model, data, history[-1])
                    viewer.user_scn.ngeom = 0
                    draw_overlays(viewer.user_scn, history)
                viewer.sync()
            if inbox.done:
                break
            time.sleep(1.0 / fps)
    return {"path": None, "frames": 0, "note": ""}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m snntd3_jax.imu.view", description="the view process of a live run (reads states on stdin)")
    p.add_argument("mode", choices=("window", "video"))
    p.add_argument("path", nargs="?", default="")
    p.add_argument("--fps", type=float, default=20.0)
    p.add_argument("--size", default="480x360")
    p.add_argument("--plain", action="store_true")
    args = p.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    inbox = _Inbox(sys.stdin.buffer)
    try:
        report = run_video(inbox, args.path, args.fps, size, args.plain) if args.mode == "video" else run_window(inbox, args.fps)
    except Exception as err:  # noqa: BLE001 - no GL context, no display, a full disk: one line back to the follower
        while not inbox.done:  # let the follower's writes go on into nothing
            time.sleep(0.05)
        text = str(err).strip().splitlines()[0][:200] if str(err).strip() else type(err).__name__
        report = {"path": None, "frames": 0, "note": f"the view failed: {text}"}
    print(json.dumps(report), flush=True)
    os._exit(0)  # skip GL teardown at exit, which can fail noisily on offscreen contexts


if __name__ == "__main__":
    main()
