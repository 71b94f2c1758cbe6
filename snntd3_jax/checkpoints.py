"""A run's checkpoints through orbax and its config as JSON: loading a file never runs code.

A run directory holds ``config.json`` and ``checkpoints/<step>/`` with three items: ``state``
(the full ``TrainState``: networks, targets, optimiser states, replay buffer, envs, RNG,
counters), ``actor`` (the actor's parameters alone) and ``meta`` (JSON: progress, timings,
evaluations), and ``checksums.json`` (snntd3_jax.checksums), written after orbax has put the
step in place. Every read checks the files it needs first; a resumed run takes the newest step
that checks out. A policy directory (the actor alone) is snntd3_jax.policy.files' format;
docs/files.md describes both.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import logging
import shutil
import time
from pathlib import Path
from typing import Any, Callable

import jax
import orbax.checkpoint as ocp

from snntd3_jax import checksums
from snntd3_jax.config import TrainConfig
from snntd3_jax.files import CheckpointError, WriteFailed, first_line, note, write_text_atomic

ITEMS = ("state", "actor", "meta")  # a step's orbax items
CHECKSUMS_KEY = "_checksums"  # in a step's meta: its writer writes checksums.json (absent before they were added)
CONFIG_KEY = "_config"  # in a step's meta: the config it was trained with (TrainConfig.to_dict)
ACTOR_ITEMS = ("actor", "meta")  # what reading a step's actor needs
DAMAGED = "damaged_checkpoints"  # where a resumed run moves the steps that did not check out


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


class _StepReadLeniently(ocp.step.Metadata):
    """A step as orbax lists it, whose orbax metadata (``_CHECKPOINT_METADATA``, read for its
    commit time when the checkpoints are opened) reads as absent when it is damaged: orbax then
    dates the step by its folder, the other steps open, and the step's checksums refuse it."""

    @property
    def init_timestamp_nsecs(self) -> int | None:
        return self._read_leniently(lambda: super(_StepReadLeniently, self).init_timestamp_nsecs)

    @property
    def commit_timestamp_nsecs(self) -> int | None:
        return self._read_leniently(lambda: super(_StepReadLeniently, self).commit_timestamp_nsecs)

    @staticmethod
    def _read_leniently(read):
        try:
            return read()
        except Exception:  # noqa: BLE001 - orbax raises many types for a damaged file
            return None


class _LenientSteps:
    """orbax's standard step names, each step listed as a ``_StepReadLeniently``."""

    def __init__(self):
        self._names = ocp.step.standard_name_format()

    def build_name(self, step: int) -> str:
        return self._names.build_name(step)

    def find_all(self, base_path):
        return (_StepReadLeniently(step=m.step, path=m.path) for m in self._names.find_all(base_path))

    def find_step(self, base_path, step: int):
        found = self._names.find_step(base_path, step)
        return _StepReadLeniently(step=found.step, path=found.path)

    def __getattr__(self, name):  # any other part of orbax's NameFormat protocol
        return getattr(self._names, name)


class RunCheckpoints:
    """The checkpoints of one run directory, each step checked against its checksums when read."""

    def __init__(self, run_dir: str | Path, max_to_keep: int = 3, read_only: bool = False):
        self.run_dir = Path(run_dir).resolve()
        self.directory = self.run_dir / "checkpoints"
        self.read_only = read_only
        self.max_to_keep = None if read_only else max_to_keep  # orbax warns that a read-only manager keeps none: we know
        self.manager = self._open()
        self._closed = False
        self.pending: int | None = None  # the step of a save started with wait=False and not yet finished
        self.last_restored: tuple[int, bool] | None = None

    def _open(self) -> ocp.CheckpointManager:
        read_only = self.read_only
        options = ocp.CheckpointManagerOptions(
            max_to_keep=self.max_to_keep, create=not read_only, read_only=read_only,
            save_interval_steps=0 if read_only else 1,
            cleanup_tmp_directories=not read_only,  # what a killed writer left half-written
            step_name_format=_LenientSteps(),  # one step's damaged orbax metadata must not stop the others
        )
        absl_logger = logging.getLogger("absl")
        level = absl_logger.level
        if read_only:  # orbax logs a warning that the directory is read-only, which we asked for
            absl_logger.setLevel(logging.ERROR)
        try:
            return ocp.CheckpointManager(self.directory, options=options, item_names=ITEMS)
        finally:
            absl_logger.setLevel(level)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def steps(self) -> list[int]:
        return sorted(self.manager.all_steps())

    def step_dir(self, step: int) -> Path:
        return self.directory / str(step)

    def save(self, step: int, state, meta: dict[str, Any], config: TrainConfig | None = None,
             wait: bool = True) -> None:
        """Writes checkpoint ``step`` (with ``config``, the one it was trained with, in its meta),
        waits for it, then writes its checksums (orbax writes to a temporary name first). A failed
        write leaves the earlier checkpoints as they were and raises WriteFailed (one line).

        ``wait=False`` returns once orbax holds the arrays on the host and is writing them on its
        own threads; ``finish_save`` then waits and writes the checksums (a later ``save`` or
        ``close`` does it first), so the caller's own writes overlap the checkpoint's. Until then
        the step has no checksums and counts as unfinished."""
        self.finish_save()  # one save at a time: orbax's saves of one manager must not overlap
        if step in self.steps():  # refused before anything is written, so that a failure below is this write's
            raise CheckpointError(f"checkpoint {step} already exists in {self.directory}")
        try:
            self.manager.save(
                step,
                args=ocp.args.Composite(
                    state=ocp.args.StandardSave(_flatten(state)),
                    actor=ocp.args.StandardSave(state.learner.actor(config.run.eval_actor if config is not None else "online")),
                    meta=ocp.args.JsonSave({**meta, CHECKSUMS_KEY: checksums.MANIFEST,
                                            **({CONFIG_KEY: config.to_dict()} if config is not None else {})}),
                ),
                force=True,
            )
        except BaseException as err:
            self._failed(step, err)
        self.pending = step
        if wait:
            self.finish_save()

    def finish_save(self) -> int | None:
        """Waits for the save in progress and writes its checksums; returns its step (None: no save
        was in progress). Raises WriteFailed as ``save`` does."""
        step, self.pending = self.pending, None
        if step is None:
            return None
        try:
            self.manager.wait_until_finished()
            checksums.write_manifest(self.step_dir(step))
        except BaseException as err:
            self._failed(step, err)
        return step

    def _failed(self, step: int, err: BaseException) -> None:
        self._discard(step)
        if not isinstance(err, Exception):
            raise err
        raise WriteFailed(f"cannot write checkpoint {step} in {self.directory}: {first_line(err)}") from None

    def _discard(self, step: int) -> None:
        """Removes what a failed save of ``step`` left (orbax's temporary folder, a step without
        checksums) once orbax has stopped, and opens the directory afresh."""
        with contextlib.suppress(Exception):
            self.manager.close()  # waits for orbax's background writes, which may still put the step in place
        for _ in range(20):  # orbax's thread of a failed save can still be making its folder: until none comes back
            leftovers = list(self.directory.glob(f"{step}.orbax-checkpoint-tmp*"))
            for leftover in leftovers:
                shutil.rmtree(leftover, ignore_errors=True)
            time.sleep(0.05)
            if not leftovers and not any(self.directory.glob(f"{step}.orbax-checkpoint-tmp*")):
                break
        if not (self.step_dir(step) / checksums.MANIFEST).is_file():
            shutil.rmtree(self.step_dir(step), ignore_errors=True)
        self.manager = self._open()

    def check_step(self, step: int, items: tuple[str, ...] = ITEMS) -> bool:
        """Checks the files of ``step`` that ``items`` need against its checksums.

        True: they match; False: the step was written before checksums were added; raises
        CheckpointError ("checkpoint damaged: FILE ...") for a changed or missing file, or a
        step whose writer did not get as far as its checksums.
        """
        step_dir = self.step_dir(step)
        if checksums.verify(step_dir, "checkpoint", only=items):
            return True
        try:
            meta = json.loads((step_dir / "meta" / "metadata").read_bytes())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise CheckpointError(f"checkpoint damaged: cannot read {step_dir / 'meta' / 'metadata'}: "
                                  f"{first_line(err)}") from None
        if isinstance(meta, dict) and CHECKSUMS_KEY in meta:
            raise CheckpointError(f"checkpoint damaged: {step_dir / checksums.MANIFEST} is missing "
                                  "(its write did not finish)")
        return False

    def newest_good_step(self, echo: Callable[[str], None] = note,
                         items: tuple[str, ...] = ITEMS) -> tuple[int, bool, list[int]]:
        """The newest step whose files check out, whether they matched checksums (False: written
        before there were any), and the newer steps that did not check out (each said in a line).

        A step written before checksums were added counts as good, with a line saying it cannot
        be checked. Raises CheckpointError when there is no checkpoint or none checks out.
        """
        damaged = []
        for step in reversed(self.steps()):
            try:
                verified = self.check_step(step, items)
            except CheckpointError as err:
                echo(f"{err}; skipping checkpoint {step}")
                damaged.append(step)
                continue
            if damaged:
                echo(f"using checkpoint {step}, the newest whose files match their checksums")
            if not verified:
                echo(self.unchecked(step))
            return step, verified, damaged
        if damaged:
            raise CheckpointError(f"no checkpoint in {self.directory} matches its checksums "
                                  f"({len(damaged)} damaged: {', '.join(map(str, damaged))})")
        raise CheckpointError(f"no checkpoint in {self.directory}")

    def unchecked(self, step: int) -> str:
        """The line that says ``step`` carries no checksums."""
        return (f"checkpoint {step} of {self.run_dir} carries no checksums (written before they were added): "
                "its files cannot be checked for damage")

    def set_aside(self, steps: list[int], echo: Callable[[str], None] = note) -> None:
        """Moves damaged steps to ``damaged_checkpoints/`` beside ``checkpoints/``, out of the way of
        the steps a resumed run writes again."""
        aside = self.run_dir / DAMAGED
        for step in steps:
            aside.mkdir(exist_ok=True)
            target = aside / str(step)
            for n in itertools.count(1):
                if not target.exists():
                    break
                target = aside / f"{step}.{n}"
            self.step_dir(step).rename(target)
            echo(f"moved the damaged checkpoint {step} to {target}")
        if steps:
            self.manager.reload()

    def _restore(self, step: int | None, what: str, check: bool, echo: Callable[[str], None], **items):
        """Restores ``items`` (orbax restore args) and ``meta`` of ``step`` (default: the newest good
        one); sets ``last_restored`` to (step, whether its files matched their checksums)."""
        needed = tuple(items) + ("meta",)
        if step is None:
            step, verified, _ = self.newest_good_step(echo, items=needed)
        elif step not in self.steps():
            raise CheckpointError(f"no checkpoint {step} in {self.directory}")
        else:
            verified = self.check_step(step, needed) if check else True
            if not verified:
                echo(self.unchecked(step))
        try:
            restored = self.manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore(), **items))
        except Exception as err:  # orbax raises many types; the caller wants one line
            raise CheckpointError(f"cannot restore {what} of {self.run_dir} step {step}: {first_line(err)}") from None
        if not isinstance(restored["meta"], dict):
            raise CheckpointError(f"checkpoint damaged: the meta of {self.run_dir} step {step} is not a JSON object")
        for key in (CHECKSUMS_KEY, CONFIG_KEY):
            restored["meta"].pop(key, None)
        self.last_restored = (step, verified)
        return restored

    def restore(self, template_state, step: int | None = None, check: bool = True, echo: Callable[[str], None] = note):
        """Returns (state, meta) of ``step`` (default: the newest good one), shaped like ``template_state``;
        ``check=False`` skips the checksums (the caller has just checked them)."""
        target = ocp.args.StandardRestore(_abstract(_flatten(template_state)))
        restored = self._restore(step, "the training state", check, echo, state=target)
        return _unflatten(template_state, restored["state"]), restored["meta"]

    def restore_actor(self, template_params, step: int | None = None, check: bool = True,
                      echo: Callable[[str], None] = note):
        """Returns (actor parameters, meta) of ``step`` (default: the newest good one)."""
        restored = self._restore(step, "the actor", check, echo, actor=ocp.args.StandardRestore(_abstract(template_params)))
        return restored["actor"], restored["meta"]

    def trained_config(self, step: int) -> TrainConfig | None:
        """The config that ``step`` was trained with, from its meta (None for steps written before
        it was kept there); check the step's files first."""
        try:
            meta = self.manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore()))["meta"]
        except Exception as err:  # orbax raises many types
            raise CheckpointError(f"cannot read the meta of {self.run_dir} step {step}: {first_line(err)}") from None
        if not isinstance(meta, dict) or CONFIG_KEY not in meta:
            return None
        try:
            return TrainConfig.from_dict(meta[CONFIG_KEY])
        except (TypeError, ValueError) as err:
            raise CheckpointError(f"the config in the meta of {self.run_dir} step {step} is not a snntd3_jax config: "
                                  f"{first_line(err)}") from None

    def close(self) -> None:
        """Finishes a save in progress (its failure is not raised here: a run that is ending on
        another error must raise that one; the unfinished step has no checksums, so a resumed run
        sets it aside) and closes orbax's manager."""
        if not self._closed:
            with contextlib.suppress(Exception):
                self.finish_save()
            self._closed = True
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
