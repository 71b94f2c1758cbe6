"""What every file the project writes shares: JSON-ready values, one-line errors, atomic writes.

Loading never runs code: parameters go through orbax, metadata through JSON, nothing through
pickle (the executable cache, which must unpickle, signs its own files; see
snntd3_jax.training.exec_cache).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np


class CheckpointError(ValueError):
    """A checkpoint, policy or config file that is missing, foreign or broken; the message is one line."""


class WriteFailed(RuntimeError):
    """A run's file that could not be written (a full disk, a lost mount); the message is one line
    and says what survived."""


def note(message: str) -> None:
    """Prints a one-line remark about the files read: on stdout, beside the results, since it is not
    an error (stderr holds errors alone, one line each)."""
    print(f"note: {message}")


def first_line(err: BaseException) -> str:
    """An exception's message cut to one line of at most 300 characters (its type if empty)."""
    text = str(err).strip()
    return text.splitlines()[0][:300] if text else type(err).__name__


def jsonable(value):
    """``value`` with numpy scalars and arrays turned into plain Python, for ``json.dumps``."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def write_text_atomic(path: str | Path, text: str) -> None:
    """Writes ``text`` to a temporary file beside ``path``, flushes it to disk, then renames it over
    ``path``: a reader sees the old file or the new one, never a part."""
    write_bytes_atomic(path, text.encode())


def write_json_atomic(path: str | Path, value: Any) -> None:
    write_text_atomic(path, json.dumps(jsonable(value), indent=2, sort_keys=True) + "\n")


def write_bytes_atomic(path: str | Path, data: bytes) -> None:
    """Writes ``data`` to a temporary file beside ``path``, flushes it to disk, then renames it over
    ``path``: a reader sees the old file or the new one, never a part."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
