"""Output paths checked before the work that fills them: one line saying what is wrong, or None.

The CLIs call these first, so that a path that cannot be written fails at once, in one line,
instead of in a traceback after the training or evaluation it was meant to keep. Missing
folders are created.
"""

from __future__ import annotations

import os
from pathlib import Path


def _blocking_file(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` (or ``path`` itself) when it is not a folder."""
    for part in (path, *path.parents):
        if part.exists():
            return None if part.is_dir() else part
    return None


def folder_problem(path: str | Path) -> str | None:
    """Creates the folder ``path`` if needed; why it cannot be written to, or None."""
    path = Path(path)
    if (blocking := _blocking_file(path)) is not None:
        return f"{blocking} is a file, not a folder"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return f"cannot create the folder {path}: {err.strerror or err}"
    if not os.access(path, os.W_OK | os.X_OK):
        return f"the folder {path} is not writable"
    return None


def file_problem(path: str | Path) -> str | None:
    """Creates the folder of the file ``path`` if needed; why the file cannot be written, or None."""
    path = Path(path)
    if path.is_dir():
        return f"{path} is a folder, not a file"
    return folder_problem(path.parent)
