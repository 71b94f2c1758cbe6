"""Checksums of a directory's files: a manifest written last, checked before anything is read.

A policy directory and each checkpoint step hold ``checksums.json``: the SHA-256 and size of
every file below the directory at the time it was written, by path relative to it. The writer
saves it after everything else, through a temporary file and a rename, so a directory whose
manifest is there was written whole; a reader checks the files it is about to read against it
first, so a changed, cut, removed or renamed file is refused in one line that names it instead
of being read as parameters. Files that the manifest does not list (a note added later) are
left alone. docs/files.md describes the formats.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path
from typing import Iterable

from snntd3_jax.files import CheckpointError, first_line, write_json_atomic

MANIFEST = "checksums.json"
FORMAT = "snntd3_jax-checksums"
VERSION = 1
_HEX = re.compile(r"[0-9a-f]{64}")


def sha256(path: Path) -> str:
    """The SHA-256 of the file at ``path``, as 64 hex digits."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def listed_files(directory: Path) -> list[str]:
    """Every regular file below ``directory`` but the manifest, as sorted relative POSIX paths."""
    found = []
    for folder, subfolders, names in os.walk(directory):
        subfolders.sort()
        for name in names:
            path = Path(folder) / name
            if path.is_file() and not path.is_symlink():
                found.append(path.relative_to(directory).as_posix())
    return sorted(p for p in found if p != MANIFEST)


def write_manifest(directory: str | Path) -> Path:
    """Writes ``directory/checksums.json`` for the files below it (atomically); returns its path."""
    directory = Path(directory)
    files = {}
    for name in listed_files(directory):
        path = directory / name
        files[name] = {"sha256": sha256(path), "bytes": path.stat().st_size}
    manifest = directory / MANIFEST
    write_json_atomic(manifest, {"format": FORMAT, "version": VERSION, "algorithm": "sha256", "files": files})
    return manifest


def _read_manifest(directory: Path, what: str) -> dict[str, dict] | None:
    """The manifest's {relative path: {"sha256", "bytes"}}, None if there is none; CheckpointError
    (one line) if it is not a manifest this code wrote."""
    path = directory / MANIFEST
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as err:
        raise CheckpointError(f"{what} damaged: cannot read {path}: {first_line(err)}") from None
    try:
        manifest = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{what} damaged: {path} is not valid JSON: {first_line(err)}") from None
    files = manifest.get("files") if isinstance(manifest, dict) else None
    if (not isinstance(manifest, dict) or manifest.get("format") != FORMAT or manifest.get("version") != VERSION
            or manifest.get("algorithm") != "sha256" or not isinstance(files, dict) or not files):
        raise CheckpointError(f"{what} damaged: {path} is not a checksum list of this format")
    for name, entry in files.items():
        safe = not name.startswith("/") and ".." not in Path(name).parts and name not in ("", ".")
        if (not safe or not isinstance(entry, dict) or not isinstance(entry.get("sha256"), str)
                or not _HEX.fullmatch(entry["sha256"]) or type(entry.get("bytes")) is not int or entry["bytes"] < 0):
            raise CheckpointError(f"{what} damaged: {path} has a malformed entry for {name!r}")
    return files


def lists(directory: str | Path, name: str) -> bool:
    """Whether ``directory`` has a readable manifest that lists the file ``name`` (False on any problem)."""
    try:
        return name in (_read_manifest(Path(directory), "") or {})
    except CheckpointError:
        return False


def verify(directory: str | Path, what: str, only: Iterable[str] | None = None) -> bool:
    """Checks the files of ``directory`` against its manifest.

    ``only`` limits the check to the listed files at the top of the directory and those below
    the named subfolders (the items a reader is about to open). Returns True when every file
    checked matches, False when the directory has no manifest; raises CheckpointError, one line
    starting "``what`` damaged: FILE", when a file is missing or differs.
    """
    directory = Path(directory)
    files = _read_manifest(directory, what)
    if files is None:
        return False
    folders = None if only is None else tuple(only)
    for name, entry in sorted(files.items()):
        top = name.split("/", 1)[0]
        if folders is not None and "/" in name and top not in folders:
            continue
        path = directory / name
        try:
            size = path.stat().st_size
            matches = size == entry["bytes"] and sha256(path) == entry["sha256"]
        except FileNotFoundError:
            raise CheckpointError(f"{what} damaged: {path} is missing") from None
        except OSError as err:
            raise CheckpointError(f"{what} damaged: cannot read {path}: {first_line(err)}") from None
        if not matches:
            raise CheckpointError(f"{what} damaged: {path} does not match its checksum")
    return True


__all__ = ["MANIFEST", "listed_files", "lists", "sha256", "verify", "write_manifest"]
