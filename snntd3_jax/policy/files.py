"""A policy directory: the trained actor alone, as ``evaluate.py`` and the policy tools read it.

It holds ``policy.json`` (format, version, the training config and notes, as JSON),
``actor/`` (the actor's parameters through orbax) and ``checksums.json`` (the SHA-256 of
every other file, written last; snntd3_jax.checksums). ``export_policy`` writes one beside
the target (``NAME.partial``) and swaps it in, so that a writer killed at any point leaves the
previous policy or the new one whole; the released policies under ``checkpoints/`` are such
directories, written before the checksums. Loading never runs code. docs/files.md describes
the format.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import jax
import numpy as np
import orbax.checkpoint as ocp

from snntd3_jax import checksums
from snntd3_jax.config import TrainConfig
from snntd3_jax.files import CheckpointError, first_line, jsonable, write_text_atomic

POLICY_FORMAT = "snntd3_jax-policy"
POLICY_VERSION = 2  # 2: the config by section; 1 (a flat config) is still read
READABLE_VERSIONS = (1, 2)
POLICY_FILES = ("policy.json", "actor", checksums.MANIFEST)  # what export_policy writes; anything else is the user's
PARTIAL, OLD = ".partial", ".old"  # the new policy while it is written, the previous one while it is swapped out


def _abstract(tree):
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


def write_policy_files(policy_dir: Path, config: TrainConfig, actor_params, info: dict[str, Any] | None) -> None:
    """Writes the actor (orbax), ``policy.json`` and, last, ``checksums.json`` into ``policy_dir``."""
    policy_dir.mkdir(parents=True, exist_ok=True)
    checkpointer = ocp.StandardCheckpointer()
    checkpointer.save(policy_dir / "actor", jax.device_get(actor_params), force=True)
    checkpointer.wait_until_finished()
    meta = {"format": POLICY_FORMAT, "version": POLICY_VERSION, "config": config.to_dict(), "info": info or {},
            "checksums": checksums.MANIFEST}  # readers refuse this directory without its checksums
    write_text_atomic(policy_dir / "policy.json", json.dumps(jsonable(meta), indent=2, sort_keys=True) + "\n")
    checksums.write_manifest(policy_dir)


def _siblings(policy_dir: Path) -> tuple[Path, Path]:
    return policy_dir.with_name(policy_dir.name + PARTIAL), policy_dir.with_name(policy_dir.name + OLD)


def _whole(directory: Path) -> bool:
    """Whether ``directory`` is a policy whose writer finished (its checksums are there and match)."""
    try:
        return checksums.verify(directory, "policy")
    except CheckpointError:
        return False


def interrupted_swap(policy_dir: Path) -> Path | None:
    """Where the policy is when a writer was killed between taking ``policy_dir`` away and putting
    the new one in its place (``policy_dir`` is missing): the new one if whole, else the previous."""
    fresh, stale = _siblings(policy_dir)
    if policy_dir.exists():
        return None
    if fresh.is_dir() and _whole(fresh):
        return fresh
    return stale if stale.is_dir() else None


def settle_policy(policy_dir: Path) -> None:
    """Finishes the swap a killed writer left (see ``interrupted_swap``) and removes its leftovers."""
    fresh, stale = _siblings(policy_dir)
    found = interrupted_swap(policy_dir)
    if found is not None:
        found.rename(policy_dir)
    for leftover in (fresh, stale):
        if leftover.exists():
            shutil.rmtree(leftover)


def export_policy(policy_dir: str | Path, config: TrainConfig, actor_params, info: dict[str, Any] | None = None) -> Path:
    """Writes the actor alone (parameters through orbax, config and notes as JSON, checksums) to
    ``policy_dir``, replacing the policy there; returns its absolute path.

    The new policy is written whole beside it first, then swapped in by renames; files of the
    user's in the old directory are carried over. A directory that holds something other than
    a policy is refused (CheckpointError) rather than replaced.
    """
    policy_dir = Path(policy_dir).resolve()
    if policy_dir.is_dir() and any(policy_dir.iterdir()) and not (policy_dir / "policy.json").is_file():
        raise CheckpointError(f"{policy_dir} exists and is not a policy directory; not replacing it")
    settle_policy(policy_dir)
    fresh, stale = _siblings(policy_dir)
    try:
        write_policy_files(fresh, config, actor_params, info)
        _carry_user_files(policy_dir, fresh)
    except BaseException:
        shutil.rmtree(fresh, ignore_errors=True)  # the previous policy stays as it was
        raise
    if policy_dir.exists():
        policy_dir.rename(stale)
    fresh.rename(policy_dir)
    shutil.rmtree(stale, ignore_errors=True)
    return policy_dir


def _carry_user_files(old: Path, new: Path) -> None:
    """Copies what the user added to the old policy directory (a README, notes) into the new one."""
    if not old.is_dir():
        return
    for entry in old.iterdir():
        if entry.name not in POLICY_FILES and not entry.name.startswith("."):
            (shutil.copytree if entry.is_dir() else shutil.copy2)(entry, new / entry.name)


def read_policy_meta(policy_dir: str | Path) -> dict[str, Any]:
    """``policy.json`` as a dict, checked for the format, version and field types (CheckpointError otherwise)."""
    path = Path(policy_dir) / "policy.json"
    try:
        meta = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{path} is not a readable policy file: {first_line(err)}") from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise CheckpointError(f"{path} is not a snntd3_jax policy (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("version") not in READABLE_VERSIONS or isinstance(meta.get("version"), bool):
        raise CheckpointError(f"{path} has policy version {meta.get('version')!r}, this code reads "
                              f"{', '.join(map(str, READABLE_VERSIONS))}")
    for key, kind in (("config", dict), ("info", dict), ("checksums", str)):
        if key in meta and not isinstance(meta[key], kind):
            raise CheckpointError(f"{path}: {key!r} must be a JSON {'object' if kind is dict else 'string'}, "
                                  f"got {type(meta[key]).__name__}")
    return meta


def check_policy_files(policy_dir: str | Path) -> bool:
    """Checks a policy directory's files against its checksums before anything is read.

    Returns True when they match, False for a policy written before checksums were added;
    raises CheckpointError ("policy damaged: FILE ...") when a file differs or is missing, or
    when ``policy.json`` says there are checksums and ``checksums.json`` is gone.
    """
    policy_dir = Path(policy_dir)
    if checksums.verify(policy_dir, "policy"):
        return True
    if "checksums" in read_policy_meta(policy_dir):
        raise CheckpointError(f"policy damaged: {policy_dir / checksums.MANIFEST} is missing")
    return False


def restore_policy_params(policy_dir: str | Path, template_params):
    """The actor's parameters, shaped like ``template_params``; CheckpointError if they cannot be read
    or are not all finite (no trained actor has a NaN or infinite weight)."""
    actor_dir = Path(policy_dir).resolve() / "actor"
    try:
        params = ocp.StandardCheckpointer().restore(actor_dir, _abstract(template_params))
    except Exception as err:
        raise CheckpointError(f"cannot read the actor parameters in {actor_dir}: {first_line(err)}") from None
    check_finite(params, actor_dir)
    return params


def check_finite(params, where: Path) -> None:
    """CheckpointError unless every parameter in ``params`` is finite."""
    if not all(np.isfinite(np.asarray(leaf)).all() for leaf in jax.tree.leaves(params)):
        raise CheckpointError(f"the actor parameters in {where} are not all finite: the files are damaged")
