"""A run's checkpoints through orbax and its config as JSON: loading a file never runs code.

A run directory holds ``config.json`` and ``checkpoints/<step>/`` with three items: ``state``
(the full ``TrainState``: networks, targets, optimiser states, replay buffer, envs, RNG,
counters), ``actor`` (the actor's parameters alone) and ``meta`` (JSON: progress, timings,
evaluations). A policy directory (the actor alone) is snntd3_jax.policy.files' format.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from snntd3_jax.config import TrainConfig
from snntd3_jax.files import CheckpointError, first_line, write_text_atomic


def _abstract(tree):
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


def _flatten(tree) -> dict[str, Any]:
    """{key path: leaf} for the non-empty leaves (orbax refuses zero-size arrays)."""
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    return {jax.tree_util.keystr(path): leaf for path, leaf in flat if getattr(leaf, "size", 1) > 0}


def _unflatten(template, flat: dict[str, Any]):
    """Rebuilds ``template``'s structure from ``_flatten`` output (empty leaves from the template)."""
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    leaves = [flat.get(jax.tree_util.keystr(path), leaf) for path, leaf in paths]
    return jax.tree_util.tree_unflatten(treedef, leaves)


class RunCheckpoints:
    """The checkpoints of one run directory."""

    def __init__(self, run_dir: str | Path, max_to_keep: int = 3, read_only: bool = False):
        self.run_dir = Path(run_dir).resolve()
        if read_only:  # orbax warns that a read-only manager keeps no new checkpoints: we know
            max_to_keep = None
        options = ocp.CheckpointManagerOptions(
            max_to_keep=max_to_keep, create=not read_only, read_only=read_only, save_interval_steps=0 if read_only else 1
        )
        absl_logger = logging.getLogger("absl")
        level = absl_logger.level
        if read_only:  # orbax logs a warning that the directory is read-only, which we asked for
            absl_logger.setLevel(logging.ERROR)
        try:
            self.manager = ocp.CheckpointManager(
                self.run_dir / "checkpoints", options=options, item_names=("state", "actor", "meta")
            )
        finally:
            absl_logger.setLevel(level)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def save(self, step: int, state, meta: dict[str, Any]) -> None:
        """Writes checkpoint ``step`` and waits for it (orbax writes to a temporary name first)."""
        self.manager.save(
            step,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave(_flatten(state)),
                actor=ocp.args.StandardSave(state.learner.actor_params),
                meta=ocp.args.JsonSave(meta),
            ),
            force=True,
        )
        self.manager.wait_until_finished()

    def _restore(self, step: int | None, what: str, **items):
        """Restores ``items`` (orbax restore args) and ``meta`` of ``step`` (default: the latest)."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise CheckpointError(f"no checkpoint in {self.run_dir / 'checkpoints'}")
        try:
            return self.manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore(), **items))
        except Exception as err:  # orbax raises many types; the caller wants one line
            raise CheckpointError(f"cannot restore {what} of {self.run_dir} step {step}: {first_line(err)}") from None

    def restore(self, template_state, step: int | None = None):
        """Returns (state, meta) of ``step`` (default: the latest), shaped like ``template_state``."""
        target = ocp.args.StandardRestore(_abstract(_flatten(template_state)))
        restored = self._restore(step, "the training state", state=target)
        return _unflatten(template_state, restored["state"]), restored["meta"]

    def restore_actor(self, template_params, step: int | None = None):
        """Returns (actor parameters, meta) of ``step`` (default: the latest)."""
        restored = self._restore(step, "the actor", actor=ocp.args.StandardRestore(_abstract(template_params)))
        return restored["actor"], restored["meta"]

    def close(self) -> None:
        self.manager.close()


def write_config(run_dir: str | Path, config: TrainConfig) -> None:
    path = Path(run_dir) / "config.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, config.to_json() + "\n")


def read_config(path: str | Path) -> TrainConfig:
    """Reads a ``TrainConfig`` from a JSON file, with a one-line error if it is not one."""
    path = Path(path)
    try:
        values = json.loads(path.read_text())
    except FileNotFoundError:
        raise CheckpointError(f"missing {path}") from None
    except (OSError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{path} is not valid JSON: {first_line(err)}") from None
    if isinstance(values, dict) and "config" in values and isinstance(values["config"], dict):
        values = values["config"]
    if not isinstance(values, dict):
        raise CheckpointError(f"{path} does not hold a training config")
    try:
        return TrainConfig.from_dict(values)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{path} is not a snntd3_jax config: {first_line(err)}") from None
