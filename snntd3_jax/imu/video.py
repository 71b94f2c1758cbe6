"""Offscreen video output that degrades to what is installed.

``.mp4`` (and other ffmpeg containers) need imageio with its ffmpeg plugin
(``pip install imageio imageio-ffmpeg``); without them the frames go to a folder of PNGs
next to the requested path, and the writer's ``note`` says so. ``.gif`` is written with
Pillow (which matplotlib already needs); it keeps every frame in memory, so use it for short
clips. Any other path is a folder of PNGs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FFMPEG_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi", ".webm")


class PngFolderWriter:
    """Frames as ``frame_00000.png`` ... in a folder, streamed to disk."""

    def __init__(self, folder: Path, note: str = ""):
        self.path = Path(folder)
        self.path.mkdir(parents=True, exist_ok=True)
        self.note = note
        self.frames = 0
        try:
            from PIL import Image

            self._save = lambda frame, p: Image.fromarray(frame).save(p)
        except ImportError:  # matplotlib can write PNGs too
            import matplotlib.image

            self._save = lambda frame, p: matplotlib.image.imsave(p, frame)

    def append(self, frame: np.ndarray) -> None:
        self._save(np.asarray(frame, dtype=np.uint8), self.path / f"frame_{self.frames:05d}.png")
        self.frames += 1

    def close(self) -> Path:
        return self.path


class GifWriter:
    """An animated GIF through Pillow; frames are held in memory until ``close``."""

    def __init__(self, path: Path, fps: float, note: str = ""):
        from PIL import Image  # noqa: F401  (fail at open, not at close)

        self.path, self.fps, self.note = Path(path), fps, note
        self.frames: list = []

    def append(self, frame: np.ndarray) -> None:
        from PIL import Image

        # palette images: a quarter of the memory of RGB, and what GIF stores anyway
        self.frames.append(Image.fromarray(np.asarray(frame, dtype=np.uint8)).quantize(colors=256))

    def close(self) -> Path:
        if self.frames:
            self.frames[0].save(
                self.path, save_all=True, append_images=self.frames[1:], duration=round(1000 / self.fps), loop=0
            )
        return self.path


class FfmpegWriter:
    """A video file through imageio's ffmpeg plugin."""

    def __init__(self, path: Path, fps: float):
        import imageio.v2 as imageio

        self.path, self.note = Path(path), ""
        self._writer = imageio.get_writer(str(path), fps=fps, macro_block_size=1)
        self.frames = 0

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(np.asarray(frame, dtype=np.uint8))
        self.frames += 1

    def close(self) -> Path:
        self._writer.close()
        return self.path


def open_video(path, fps: float):
    """A writer with ``append(frame)``, ``close() -> Path`` and ``note`` (why it fell back, or "")."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in FFMPEG_SUFFIXES:
        try:
            return FfmpegWriter(path, fps)
        except Exception as err:  # noqa: BLE001 - ImportError, or imageio without its ffmpeg backend
            folder = path.with_name(path.stem + "_frames")
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            return PngFolderWriter(
                folder,
                note=f"could not write {path.name} ({reason}; pip install imageio imageio-ffmpeg): wrote PNG frames to {folder}",
            )
    if suffix == ".gif":
        try:
            return GifWriter(path, fps)
        except ImportError:
            folder = path.with_name(path.stem + "_frames")
            return PngFolderWriter(
                folder, note=f"Pillow is not installed: wrote PNG frames to {folder} instead of {path.name}"
            )
    return PngFolderWriter(path)
