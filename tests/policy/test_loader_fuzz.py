"""The loaders against policy and checkpoint directories damaged at random.

Each case copies a small directory written once (a tiny policy; a run with two checkpoints of
a stand-in state), damages it one way (bytes changed, a file cut, emptied, grown, removed,
renamed or replaced by a folder, a folder removed, a JSON field given a value of the wrong
type) and loads it. A load must end in one of two ways: a one-line CheckpointError, or a
result whose files matched their checksums and whose parameters are bit for bit those that
were written (of the step it says it is, for a run). Anything else, a traceback or a result
that differs, fails. A few cases also rewrite the checksums after a JSON edit, as a careless
hand edit would, to reach the JSON readers behind them: those must end in a one-line error or
in the parameters that were written.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from snntd3_jax import checksums
from snntd3_jax.checkpoints import RunCheckpoints, write_config
from snntd3_jax.files import CheckpointError
from snntd3_jax.policy.files import export_policy
from snntd3_jax.policy.loader import load_policy
from tests.helpers import same_tree, small_state, tiny_config

POLICY_CASES = 240
RUN_CASES = 120
WRONG_TYPES = (None, True, -1, 1e300, "text", [], [1, "x"], {}, {"a": None})


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    """A tiny policy and a run with checkpoints 1 and 2, each written once."""
    root = tmp_path_factory.mktemp("originals")
    config = tiny_config()
    states = {1: small_state(config, 1.0), 2: small_state(config, 2.0)}
    export_policy(root / "policy", config, states[1].learner.actor_params, info={"fill": 1.0})
    write_config(root / "run", config)
    checkpoints = RunCheckpoints(root / "run")
    for step, state in states.items():
        checkpoints.save(step, state, {"chunk": step}, config)
    checkpoints.close()
    return root, config, states


def files_below(directory: Path) -> list[Path]:
    return sorted(p for p in directory.rglob("*") if p.is_file())


def wrong_type(value, rng):
    """A JSON value of another type than ``value``."""
    choices = [v for v in WRONG_TYPES if type(v) is not type(value)]
    return choices[rng.integers(len(choices))]


def edit_json(path: Path, rng) -> bool:
    """Gives one field of the JSON file at ``path`` a value of the wrong type; False if it is not JSON."""
    try:
        data = json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError):
        return False
    nodes = []  # (container, key) of every field, nested ones too

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            nodes.append((node, key))
            walk(value)

    walk(data)
    if not nodes:
        return False
    node, key = nodes[rng.integers(len(nodes))]
    node[key] = wrong_type(node[key], rng)
    path.write_text(json.dumps(data))
    return True


def is_json(path: Path) -> bool:
    try:
        json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError):
        return False
    return True


def damage(directory: Path, rng, kinds: tuple[str, ...]) -> str:
    """Damages ``directory`` one way, chosen at random; returns what was done. ``kinds == ("json",)``
    picks among the JSON files alone."""
    files = files_below(directory)
    if kinds == ("json",):
        files = [f for f in files if is_json(f)]
    target = files[rng.integers(len(files))]
    kind = kinds[rng.integers(len(kinds))]
    data = target.read_bytes()
    if kind == "json" and not edit_json(target, rng):
        kind = "bytes"
    if kind == "bytes" and data:
        changed = bytearray(data)
        for i in rng.choice(len(data), size=min(len(data), int(rng.integers(1, 201))), replace=False):
            changed[i] = (changed[i] + int(rng.integers(1, 256))) % 256  # a different byte
        target.write_bytes(bytes(changed))
    elif kind in ("cut", "bytes"):
        target.write_bytes(data[: int(rng.integers(0, max(len(data), 1)))])
    elif kind == "grow":
        target.write_bytes(data + rng.bytes(int(rng.integers(1, 100))))
    elif kind == "remove":
        target.unlink()
    elif kind == "rename":
        target.rename(target.with_name(target.name + ".moved"))
    elif kind == "folder":
        target.unlink()
        target.mkdir()
    elif kind == "remove folder":
        folders = sorted({p.parent for p in files if p.parent != directory})
        target = folders[rng.integers(len(folders))] if folders else target
        shutil.rmtree(target)
    return f"{kind} {target.relative_to(directory)}"


KINDS = ("bytes", "bytes", "cut", "grow", "remove", "rename", "folder", "remove folder", "json", "json")


def load_outcome(path: Path):
    """(policy, notes) or (CheckpointError, notes); anything else raised fails the test."""
    notes: list[str] = []
    try:
        return load_policy(path, echo=notes.append), notes
    except CheckpointError as err:
        return err, notes


def test_damaged_policies_are_refused_in_one_line_or_load_unchanged(originals, tmp_path):
    root, config, states = originals
    rng = np.random.default_rng(20250601)
    refused = 0
    for case in range(POLICY_CASES):
        copy = tmp_path / f"policy{case}"
        shutil.copytree(root / "policy", copy)
        resign = case % 8 == 7  # a JSON edit with the checksums written again
        what = damage(copy, rng, ("json",) if resign else KINDS)
        if resign:
            checksums.write_manifest(copy)
        result, notes = load_outcome(copy)
        if not resign:  # every file is in the checksums: any change is found before anything is read
            assert isinstance(result, CheckpointError) and str(result).startswith("policy damaged: "), (what, result)
        if isinstance(result, CheckpointError):
            refused += 1
            assert "\n" not in str(result) and len(str(result)) < 600, (what, str(result))
        else:
            assert result.verified and not notes, (what, notes)
            assert same_tree(result.params, states[1].learner.actor_params), what
            if not resign:
                assert result.config == config and result.info == {"fill": 1.0}, what
        shutil.rmtree(copy)
    assert refused > POLICY_CASES * 7 // 8  # and some of the edits behind rewritten checksums


def test_damaged_runs_fall_back_to_a_checkpoint_that_checks_out(originals, tmp_path):
    root, config, states = originals
    rng = np.random.default_rng(20250602)
    fell_back = refused = 0
    for case in range(RUN_CASES):
        copy = tmp_path / f"run{case}"
        shutil.copytree(root / "run", copy)
        part = copy / "checkpoints" / ("2" if case % 3 else "1")  # the newest, mostly
        what = damage(part if case % 10 else copy, rng, KINDS)
        result, notes = load_outcome(copy)
        if isinstance(result, CheckpointError):
            refused += 1
            assert "\n" not in str(result), (what, str(result))
        else:
            step = result.info["chunk"]
            assert result.verified and same_tree(result.params, states[step].learner.actor_params), what
            assert result.config == config, what  # the config the step was trained with, whatever config.json says
            fell_back += step == 1
            if (copy / "checkpoints" / "2").is_dir():  # else there is no step 2 to skip
                assert (step == 1) == bool(notes), (what, notes)  # skipping the damaged step 2 is said
        # the whole training state, as --resume reads it
        checkpoints = RunCheckpoints(copy, read_only=True)
        try:
            state, meta = checkpoints.restore(states[1], echo=lambda line: None)
            assert same_tree(state, states[meta["chunk"]]), what
        except CheckpointError as err:
            assert "\n" not in str(err), (what, str(err))
        finally:
            checkpoints.close()
        shutil.rmtree(copy)
    assert fell_back >= RUN_CASES // 4 and refused <= RUN_CASES // 4, (fell_back, refused)


def test_a_legacy_policy_damaged_so_that_its_weights_are_not_finite_is_refused(tmp_path):
    """A policy written before checksums (the released one) cannot be checked file by file; a
    damage that leaves non-finite weights, as 200 changed bytes of its parameter file did, is
    still refused."""
    from tests.helpers import ROOT

    copy = tmp_path / "released"
    shutil.copytree(ROOT / "checkpoints" / "reacher3d_snn", copy)
    data_file = max((copy / "actor").rglob("*"), key=lambda p: p.stat().st_size if p.is_file() else 0)
    rng = np.random.default_rng(0)
    changed = bytearray(data_file.read_bytes())
    for i in rng.choice(len(changed), 200, replace=False):
        changed[i] = rng.integers(256)
    data_file.write_bytes(bytes(changed))
    result, notes = load_outcome(copy)
    assert isinstance(result, CheckpointError) and "not all finite" in str(result)
    assert len(notes) == 1 and "carries no checksums" in notes[0]


@pytest.mark.parametrize("damage_metadata", [
    lambda data: json.dumps({**json.loads(data), "item_handlers": True}).encode(),  # a field of the wrong type
    lambda data: data[: len(data) // 2],  # cut short
    lambda data: b"\xff\xfe not json",
])
def test_a_step_whose_orbax_metadata_is_damaged_does_not_keep_the_others_from_loading(originals, tmp_path, damage_metadata):
    """orbax reads every step's _CHECKPOINT_METADATA when it opens a run's checkpoints: a damaged one
    must leave the run loadable from the step before it, for the loader and for --resume."""
    root, config, states = originals
    copy = tmp_path / "run"
    shutil.copytree(root / "run", copy)
    metadata = copy / "checkpoints" / "2" / "_CHECKPOINT_METADATA"
    metadata.write_bytes(damage_metadata(metadata.read_bytes()))
    notes: list[str] = []
    policy = load_policy(copy, echo=notes.append)
    assert policy.info["chunk"] == 1 and same_tree(policy.params, states[1].learner.actor_params)
    assert any("checkpoint damaged" in n and "_CHECKPOINT_METADATA" in n for n in notes), notes
    checkpoints = RunCheckpoints(copy)  # as train.py --resume opens them, writable
    try:
        assert checkpoints.steps() == [1, 2]
        state, meta = checkpoints.restore(states[1], echo=notes.append)
        assert meta["chunk"] == 1 and same_tree(state, states[1])
    finally:
        checkpoints.close()
