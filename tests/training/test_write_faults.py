"""Faults during writes lose nothing: a writer killed at any point, or a disk that fills, leaves the
previous checkpoint and policy whole and loadable, and the next write goes through.

The kills run tests/training/_killed_writer.py in processes of their own (SIGKILL cannot be
caught, so nothing of ours runs after it); the full disk is simulated in this process by making
one file's write fail with ENOSPC (tests.helpers.DiskFull).
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from snntd3_jax import checksums
from snntd3_jax.checkpoints import RunCheckpoints, write_config
from snntd3_jax.files import CheckpointError, WriteFailed
from snntd3_jax.policy.files import export_policy
from snntd3_jax.policy.loader import load_policy
from tests.helpers import ROOT, DiskFull, same_tree, small_state, tiny_config


def killed_writer(out: Path, kill_at: int, mode: str = "writes") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tests.training._killed_writer", mode, str(out), str(kill_at)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)


def operations(tmp_path: Path, mode: str = "writes") -> list[str]:
    """The watched file operations of an uninterrupted run of the writer, in order (1-based below)."""
    done = killed_writer(tmp_path / "count", 0, mode)
    assert done.returncode == 0 and "DONE" in done.stdout, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    count = int(next(line for line in lines if line.startswith("OPS "))[4:])
    ops = lines[lines.index(f"OPS {count}") + 1:-1]
    assert len(ops) == count > 20
    return ops


def index_of(ops: list[str], start: str, end: str = "") -> int:
    """1-based index of the first operation that starts with ``start`` and ends with ``end``."""
    return next(i for i, op in enumerate(ops, 1) if op.startswith(start) and op.endswith(end))


def kill_points(ops: list[str]) -> dict[str, int]:
    """The moments worth a kill: each step of a checkpoint and a policy write, named."""
    step_in_place = index_of(ops, "rename", "/checkpoints/2.orbax-checkpoint-tmp")
    policy_start = index_of(ops, "mkdir", "/policy.partial")
    return {
        "before anything": 1,
        "orbax writing the step": step_in_place - 4,
        "step whole, not in place": step_in_place,
        "step in place, no checksums": step_in_place + 1,
        "checksums written, not renamed": step_in_place + 3,  # after their open and fsync
        "policy being written": policy_start + 3,
        "policy whole, not swapped": index_of(ops, "rename", "/policy"),
        "between the renames": index_of(ops, "rename", "/policy.partial"),
        "removing the previous": index_of(ops, "rename", "/policy.partial") + 5,
    }


def test_a_writer_killed_at_any_point_leaves_the_previous_checkpoint_and_policy_whole(tmp_path):
    ops = operations(tmp_path)
    points = kill_points(ops)
    checkpoint_done = next(i for i, op in enumerate(ops, 1) if op.startswith("replace") and "/checkpoints/2/" in op)
    policy_swapped = points["between the renames"]  # killed here or later: the new policy is the one found
    config = tiny_config()
    want = {1: small_state(config, 1.0), 2: small_state(config, 2.0)}
    mine = b"notes of the user's, beside the run\n"

    def kill(item):
        name, k = item
        out = tmp_path / f"k{k}"
        out.mkdir()
        (out / "notes.txt").write_bytes(mine)
        return name, k, out, killed_writer(out, k)

    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(kill, points.items()))
    for name, k, out, done in results:
        assert done.returncode == -9 and "DONE" not in done.stdout, (name, done.stderr[-2000:])
        assert (out / "notes.txt").read_bytes() == mine, name
        assert (out / "config.json").read_bytes() == (tmp_path / "count" / "config.json").read_bytes(), name
        notes = []
        # the checkpoint: the newest that checks out is the new one once its checksums are in place
        checkpoints = RunCheckpoints(out)  # as a resumed run opens it: orbax's half-written folders go
        step, verified, damaged = checkpoints.newest_good_step(notes.append)
        assert verified and step == (2 if k > checkpoint_done else 1), (name, notes)
        state, meta = checkpoints.restore(want[1], step, check=False)
        assert same_tree(state, want[step]) and meta["chunk"] == step, name
        checkpoints.set_aside(damaged, notes.append)
        if step == 1:
            checkpoints.save(2, want[2], {"chunk": 2})  # a resumed run writes the step again
        assert checkpoints.newest_good_step(notes.append)[:2] == (2, True), name
        checkpoints.close()
        # the policy: the previous one until the new one is whole and swapped in, never a mix
        policy = load_policy(out / "policy", echo=notes.append)
        fill = 2.0 if k >= policy_swapped else 1.0
        assert policy.verified and policy.info == {"fill": fill}, (name, notes)
        assert same_tree(policy.params, want[int(fill)].learner.actor_params), name
        export_policy(out / "policy", config, want[1].learner.actor_params, info={"fill": 3.0})
        assert load_policy(out / "policy", echo=notes.append).info == {"fill": 3.0}, name
        expected = ["checkpoints", "config.json", "notes.txt", "policy"] + (["damaged_checkpoints"] if damaged else [])
        assert sorted(p.name for p in out.iterdir()) == sorted(expected), name


@pytest.mark.parametrize("wait", [True, False], ids=["waited", "deferred"])
def test_a_full_disk_during_a_checkpoint_keeps_the_earlier_one(tmp_path, wait):
    """Each of the files Python writes for a checkpoint fails in turn; the earlier step stays whole
    and the failed one leaves nothing behind. Deferred: the save returns while orbax writes, and
    the failure is raised where the run waits for it (``finish_save``)."""
    config = tiny_config()
    a, b = small_state(config, 1.0), small_state(config, 2.0)
    write_config(tmp_path, config)
    checkpoints = RunCheckpoints(tmp_path)
    checkpoints.save(1, a, {"chunk": 1})
    failures = 0
    for n in range(1, 40):
        message = None
        with DiskFull(n) as disk:
            try:
                checkpoints.save(2, b, {"chunk": 2}, wait=wait)
                assert checkpoints.finish_save() == (None if wait else 2)
            except WriteFailed as err:
                message = str(err)
        if not disk.hit:
            break
        assert message is not None, n  # no failure goes unsaid
        failures += 1
        assert "\n" not in message and "No space left on device" in message and "checkpoint 2" in message, message
        assert checkpoints.steps() == [1], n
        assert sorted(p.name for p in checkpoints.directory.iterdir()) == ["1"], n
        state, _ = checkpoints.restore(a, echo=pytest.fail)
        assert same_tree(state, a), n
    assert failures >= 8  # orbax's metadata, its commit marks, the meta item and our checksums
    assert checkpoints.steps() == [1, 2]  # the write that did not fail
    state, _ = checkpoints.restore(a, echo=pytest.fail)
    assert same_tree(state, b)
    checkpoints.close()


def test_a_full_disk_during_a_policy_write_keeps_the_previous_policy(tmp_path):
    config = tiny_config()
    a, b = small_state(config, 1.0), small_state(config, 2.0)
    policy_dir = tmp_path / "policy"
    export_policy(policy_dir, config, a.learner.actor_params, info={"fill": 1})
    failures = 0
    for n in range(1, 20):
        with DiskFull(n) as disk:
            try:
                export_policy(policy_dir, config, b.learner.actor_params, info={"fill": 2})
            except OSError as err:
                assert err.errno == 28
        if not disk.hit:
            break
        failures += 1
        assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"], n  # no half-written policy beside it
        policy = load_policy(policy_dir, echo=pytest.fail)
        assert policy.verified and policy.info == {"fill": 1} and same_tree(policy.params, a.learner.actor_params), n
    assert failures >= 4
    assert load_policy(policy_dir, echo=pytest.fail).info == {"fill": 2}


def test_a_policy_swap_cut_short_is_found_and_finished(tmp_path):
    """Killed between moving the old policy aside and putting the new one in place: a reader finds
    the new one (whole, by its checksums), and the next write puts it in place first."""
    config = tiny_config()
    a, b = small_state(config, 1.0), small_state(config, 2.0)
    policy_dir = tmp_path / "policy"
    export_policy(policy_dir, config, a.learner.actor_params, info={"fill": 1})
    export_policy(tmp_path / "policy.partial", config, b.learner.actor_params, info={"fill": 2})
    policy_dir.rename(tmp_path / "policy.old")
    notes = []
    assert load_policy(policy_dir, echo=notes.append).info == {"fill": 2}
    assert len(notes) == 1 and "policy.partial" in notes[0]
    (tmp_path / "policy.partial" / checksums.MANIFEST).unlink()  # the new one not yet whole: the old one counts
    notes.clear()
    assert load_policy(policy_dir, echo=notes.append).info == {"fill": 1} and "policy.old" in notes[0]
    export_policy(policy_dir, config, b.learner.actor_params, info={"fill": 3})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy"]
    assert load_policy(policy_dir, echo=pytest.fail).info == {"fill": 3}


def test_export_refuses_a_folder_that_is_not_a_policy_and_keeps_the_users_files(tmp_path):
    config = tiny_config()
    params = small_state(config, 1.0).learner.actor_params
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(CheckpointError, match="not a policy directory"):
        export_policy(tmp_path / "mine", config, params)
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["thesis.tex"]
    export_policy(tmp_path / "policy", config, params, info={"fill": 1})
    (tmp_path / "policy" / "README.md").write_text("how this policy was trained")
    export_policy(tmp_path / "policy", config, params, info={"fill": 2})
    assert (tmp_path / "policy" / "README.md").read_text() == "how this policy was trained"
    assert load_policy(tmp_path / "policy", echo=pytest.fail).info == {"fill": 2}
