"""The run loop's background writes and its account of the wall clock."""

import threading
import time

import pytest

from tests.helpers import tiny_config
from snntd3_jax.training.hooks import Background
from snntd3_jax.training.programs import forget_compiled
from snntd3_jax.training.run_dir import CLOCKED, run_training


def test_a_failed_background_write_raises_on_the_loops_thread():
    background = Background()
    background.submit(lambda: 1 / 0)
    time.sleep(0.05)
    with pytest.raises(ZeroDivisionError):
        background.submit(lambda: None)  # the next submit reports the earlier failure
    background = Background()
    background.submit(lambda: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        background.close()  # or closing does, after waiting for it


def test_writes_run_in_order_off_the_callers_thread():
    background = Background()
    seen = []
    for i in range(20):
        background.submit(lambda i=i: seen.append((i, threading.current_thread() is threading.main_thread())))
    background.close()
    assert seen == [(i, False) for i in range(20)]


def test_tensorboard_opens_off_the_loop_and_the_summary_accounts_for_the_wall_clock(tmp_path):
    """A TensorBoard writer that takes a second to open (torch's import) does not hold up training
    and gets every row; setup, compile, init, training, evaluation and writes are disjoint parts
    of the run's wall clock."""
    written, opened_on = [], []

    class SlowWriter:
        def __init__(self, path):
            time.sleep(1.0)
            opened_on.append(threading.current_thread() is threading.main_thread())

        def add_scalar(self, key, value, step):
            written.append((key, step))

        def flush(self):
            pass

        def close(self):
            written.append(("closed", -1))

    config = tiny_config(eval_every=1, total_steps=16 + 4 * 4 * 2)
    forget_compiled()  # compile here: the compile is one of the parts accounted for
    called = time.time()
    summary = run_training(config, tmp_path / "run", echo=lambda s: None, tensorboard=SlowWriter)
    returned = time.time()
    # the run's span on the host's clock lies inside the call and is its wall clock
    assert called <= summary["started_unix"] < summary["ended_unix"] <= returned
    assert summary["ended_unix"] - summary["started_unix"] == pytest.approx(summary["wall_s"], abs=0.01)
    assert opened_on == [False]
    steps = sorted({step for key, step in written if key == "held_rate"})
    assert len(steps) == summary["chunks"] and written[-1] == ("closed", -1)
    parts = ("setup_s", "compile_s", "init_s", "train_s", "eval_s", "write_s")
    assert all(summary[name] > 0 for name in parts)
    assert summary["prepare_s"] >= 0 and summary["hooks_s"] > 0  # the programs' shapes; the progress line, the log
    assert set(summary["hooks_s_each"]) >= {"Evaluator", "CsvLog", "Progress", "RunFiles"}
    # every clocked part is in the wall clock once, and little of it is in none
    assert summary["unclocked_s"] == pytest.approx(summary["wall_s"] - sum(summary[name] for name in CLOCKED))
    assert -0.01 < summary["unclocked_s"] < 0.05 * summary["wall_s"] + 0.1, summary
    assert summary["write_s"] > 0.01  # the checkpoint and the policies, at least


@pytest.mark.parametrize("every_s, saved", [(1e9, [3]), (1e-9, [1, 2, 3])])
def test_checkpoints_follow_the_wall_clock(tmp_path, every_s, saved):
    """With checkpoint_every 0, a checkpoint is due once checkpoint_every_s has passed since the
    last one; the last chunk's is always written."""
    from snntd3_jax.checkpoints import RunCheckpoints

    config = tiny_config(checkpoint_every=0, checkpoint_every_s=every_s, total_steps=48)  # 3 chunks
    summary = run_training(config, tmp_path / "run", echo=lambda s: None)
    assert summary["chunks"] == 3
    assert RunCheckpoints(tmp_path / "run", read_only=True).manager.all_steps() == saved


def test_the_learning_curve_is_drawn_off_the_loops_thread_before_the_later_hooks_finish(tmp_path, monkeypatch):
    import csv

    from snntd3_jax.training import run_dir as run_dir_module
    from snntd3_jax.training.hooks import LOG_FIELDS

    with open(tmp_path / "log.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=LOG_FIELDS, restval="")
        writer.writeheader()
        for chunk in (1, 2):
            writer.writerow({"chunk": chunk, "env_steps": chunk * 100, "episode_return": -chunk, "reached_rate": 0.5,
                             "held_rate": 0.25, "eval_reached_rate": 0.5 if chunk == 2 else "",
                             "eval_held_rate": 0.25 if chunk == 2 else ""})
    drawn, plot = [], run_dir_module.plot_curve
    release = threading.Event()

    def watched_plot(folder):
        release.wait(5)  # drawn only once the loop's thread has gone on to the next hooks
        drawn.append(threading.current_thread() is threading.main_thread())
        plot(folder)

    monkeypatch.setattr(run_dir_module, "plot_curve", watched_plot)
    background = Background()
    run_dir_module.CurvePlot(tmp_path, background).finish(None)
    assert not drawn and not (tmp_path / "learning_curve.png").exists()  # finish returned before the drawing
    release.set()
    background.close()
    assert drawn == [False] and (tmp_path / "learning_curve.png").stat().st_size > 0
    hooks, files = run_dir_module._hooks(tmp_path, None, False, True, Background(), lambda folder: None)
    names = [type(h).__name__ for h in hooks]
    assert names.index("CsvLog") < names.index("CurvePlot") < names.index("Checkpointer") < names.index("RunFiles")


def test_the_last_checkpoint_is_written_while_the_final_policy_is_and_finished_before_the_summary(tmp_path,
                                                                                                   monkeypatch):
    """The last chunk's checkpoint is started, the final policy written meanwhile, and the run waits
    for the checkpoint (its checksums written) before the summary says the run ended."""
    from snntd3_jax import checksums
    from snntd3_jax.checkpoints import RunCheckpoints
    from snntd3_jax.training import run_dir as run_dir_module

    run = tmp_path / "run"
    events = []
    finish_save, write_policy = RunCheckpoints.finish_save, run_dir_module.write_policy

    def watched_finish(self):
        step = self.pending
        if step is not None:
            events.append(("wait", step, (self.step_dir(step) / checksums.MANIFEST).exists(),
                           (run / "summary.json").exists()))
        return finish_save(self)

    def watched_policy(folder, *args, **kwargs):
        events.append(("policy", folder.name))
        return write_policy(folder, *args, **kwargs)

    monkeypatch.setattr(RunCheckpoints, "finish_save", watched_finish)
    monkeypatch.setattr(run_dir_module, "write_policy", watched_policy)
    config = tiny_config(checkpoint_every=0, checkpoint_every_s=1e9, total_steps=48)  # 3 chunks, one checkpoint
    summary = run_training(config, run, echo=lambda s: None)
    assert summary["chunks"] == 3
    # started before the final policy, waited for after it: no checksums yet, no summary yet
    assert events[-2:] == [("policy", "policy"), ("wait", 3, False, False)], events
    checkpoints = RunCheckpoints(run, read_only=True)
    assert checkpoints.newest_good_step(pytest.fail)[:2] == (3, True)  # whole, and its checksums match
