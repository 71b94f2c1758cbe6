"""Loading the arm's MJCF, with errors that name the file."""

from __future__ import annotations

import os
from pathlib import Path

import mujoco

ASSET = Path(__file__).resolve().parent / "assets" / "reacher3d.xml"


class ModelLoadError(ValueError):
    """An MJCF file that is missing or does not compile; the message is one line."""


def load_model(path: str | os.PathLike | None = None) -> mujoco.MjModel:
    """Compiles the MJCF at ``path`` (default: the packaged arm) into an MjModel."""
    path = Path(path) if path is not None else ASSET
    if not path.is_file():
        raise ModelLoadError(f"MJCF file not found: {path}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except Exception as err:  # mujoco raises ValueError with a multi-line message
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ModelLoadError(f"could not load MJCF file {path}: {first}") from None
    for name, kind in (("fingertip", mujoco.mjtObj.mjOBJ_SITE), ("target", mujoco.mjtObj.mjOBJ_BODY)):
        if mujoco.mj_name2id(model, kind, name) < 0:
            raise ModelLoadError(f"MJCF file {path} has no {name!r} {kind.name[6:].lower()}")
    if model.nu != 3 or model.nq != 3:
        raise ModelLoadError(f"MJCF file {path} must have 3 hinge joints and 3 motors, has nq={model.nq} nu={model.nu}")
    return model
