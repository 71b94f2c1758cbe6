"""End-to-end: train.py and evaluate.py, checkpoints, resume, divergence, bad checkpoints."""

import csv
import importlib.util
import json
import os
import shutil
import subprocess
import sys

import jax
import numpy as np
import pytest

from tests.helpers import DiskFull, tiny_config
from snntd3_jax.checkpoints import RunCheckpoints
from snntd3_jax.training.run_dir import TrainingDiverged, run_training
from snntd3_jax.policy.loader import load_policy
from snntd3_jax.training.trainer import make_train

from tests.helpers import ROOT
TINY_ARGS = [  # the design's recipe (the defaults before 2026-12) at CPU size, as tests.helpers.tiny_config
    "--preset", "design", "--num-envs", "4", "--hidden", "16", "--timesteps", "2", "--batch-size", "16", "--updates-per-iter", "2",
    "--buffer-size", "256", "--warmup-steps", "16", "--iters-per-chunk", "4", "--total-steps", "48",
    "--eval-every", "2", "--eval-episodes", "4", "--checkpoint-every", "1", "--episode-length", "20",
]


def run_cli(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def _script(name):
    """The module behind ``train.py`` or ``evaluate.py`` (the scripts only call its main)."""
    from snntd3_jax.cli import evaluate, train

    return {"train": train, "evaluate": evaluate}[name]


def main_in_process(capsys, script, *args):
    """``script``'s main() in this process: (exit code, stdout, stderr); an escaping exception fails the test.

    Most error cases run this way instead of in a new interpreter, which would import JAX each
    time; one case of each kind still runs as a real process.
    """
    capsys.readouterr()
    code = _script(script.removesuffix(".py")).main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """One tiny run of the train.py CLI, shared by the CLI tests below."""
    out = tmp_path_factory.mktemp("cli") / "run"
    train = run_cli("train.py", *TINY_ARGS, "--out", str(out))
    assert train.returncode == 0, train.stderr
    return out, train.stdout


def test_train_then_evaluate_cli(trained_run, tmp_path):
    out, stdout = trained_run
    assert "steps/s" in stdout and "done:" in stdout
    for name in ("config.json", "log.csv", "learning_curve.png", "summary.json", "policy/policy.json"):
        assert (out / name).is_file(), name
    assert RunCheckpoints(out, read_only=True).latest_step() == 3  # 48 steps / 4 envs / 4 iterations per chunk
    result = tmp_path / "eval.json"
    evaluate = run_cli("evaluate.py", "--checkpoint", str(out), "--episodes", "4", "--json", str(result))
    assert evaluate.returncode == 0, evaluate.stderr
    figures = json.loads(result.read_text())
    for key in ("episodes", "reached_rate", "held_rate", "final_distance_mm_median", "exec_time_ms_median", "exec_time_ms_p95"):
        assert key in figures
    assert figures["episodes"] == 4 and figures["exec_time_ms_median"] > 0


@pytest.mark.slow  # a CLI run of evaluate.py (38 s on two cores); start poses: tests/envs/test_start_poses.py
def test_evaluate_from_wide_start_poses(trained_run, tmp_path):
    out, _ = trained_run
    result = tmp_path / "wide.json"
    evaluate = run_cli("evaluate.py", "--checkpoint", str(out), "--episodes", "3", "--backend", "classic",
                       "--start-poses", "wide", "--json", str(result))
    assert evaluate.returncode == 0, evaluate.stderr
    figures = json.loads(result.read_text())
    assert figures["start_poses"] == "wide" and figures["episodes"] == 3
    refused = run_cli("evaluate.py", "--checkpoint", str(out), "--start-poses", "bent")
    assert refused.returncode == 2 and "Traceback" not in refused.stderr


def test_target_actor_scores_both_actors_of_each_checkpoint_on_the_same_targets(trained_run, tmp_path, capsys):
    from benchmarks import target_actor

    out, _ = trained_run
    report = target_actor.compare(out, episodes=4, seed=5)
    assert [(r["step"], r["actor"]) for r in report["rows"]] == [(s, a) for s in (1, 2, 3) for a in ("online", "target")]
    assert [r["env_steps"] for r in report["rows"][::2]] == [16, 32, 48]  # each checkpoint's own state
    online, target = report["rows"][-2:]
    # the target actor lags the online one (tau 0.005), so the same targets end at other distances
    assert online["final_distance_mm_median"] != target["final_distance_mm_median"]
    again = target_actor.compare(out, episodes=4, seed=5, steps=[3])["rows"]
    assert again == [online, target]  # one key: the same targets and start poses each time
    with pytest.raises(SystemExit, match="no checkpoint step"):
        target_actor.compare(out, episodes=4, seed=5, steps=[9])
    with pytest.raises(SystemExit):
        target_actor.main(["--run", str(tmp_path)])  # no checkpoints there: a usage error
    assert "is not a run directory" in capsys.readouterr().err


def test_a_run_directory_with_a_run_is_kept_unless_overwrite(trained_run, tmp_path):
    out, _ = trained_run
    before = (out / "log.csv").read_bytes()
    refused = run_cli("train.py", *TINY_ARGS, "--out", str(out))
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1, refused.stderr
    assert "already holds a run" in refused.stderr and "--overwrite" in refused.stderr and "--resume" in refused.stderr
    assert (out / "log.csv").read_bytes() == before and RunCheckpoints(out, read_only=True).latest_step() == 3
    # --overwrite on a copy: a shorter run leaves no checkpoint of the longer one for --resume to find
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "notes.txt").write_text("mine")
    shorter = [*TINY_ARGS[:TINY_ARGS.index("--total-steps")], "--total-steps", "32", *TINY_ARGS[TINY_ARGS.index("--total-steps") + 2:]]
    redone = run_cli("train.py", *shorter, "--out", str(copy), "--overwrite")
    assert redone.returncode == 0, redone.stderr
    assert RunCheckpoints(copy, read_only=True).latest_step() == 2 and not (copy / "checkpoints" / "3").exists()
    assert (copy / "notes.txt").read_text() == "mine"  # only the run's own outputs are replaced
    assert len((copy / "log.csv").read_text().splitlines()) == 1 + 2  # header and the new run's two chunks


def test_run_directory_problems_are_one_line(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    result = run_cli("train.py", *TINY_ARGS, "--out", str(a_file))
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "is a file" in result.stderr, result.stderr
    for out, words in ((a_file, "is a file"), (a_file / "below", f"{a_file} is a file")):
        for extra in ([], ["--sweep", "seed=0,1"]):
            code, _, err = main_in_process(capsys, "train.py", *TINY_ARGS, "--out", out, *extra)
            assert code == 2 and err.count("\n") == 1 and words in err, err


def test_output_paths_that_cannot_be_written_fail_before_the_work(tmp_path, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    release = str(ROOT / "checkpoints" / "reacher3d_snn")
    results = [main_in_process(capsys, "evaluate.py", "--checkpoint", release, "--json", tmp_path),
               main_in_process(capsys, "evaluate.py", "--checkpoint", release, "--imu", "synthetic", "--plot", a_file / "p.png")]
    export = run_cli("-m", "snntd3_jax.policy.nir", "--checkpoint", release, "--nir", str(tmp_path))
    results.append((export.returncode, export.stdout, export.stderr))
    for code, out, err in results:
        assert code == 2 and err.count("\n") == 1, err
        assert ("is a folder, not a file" in err) or (f"{a_file} is a file" in err), err
        assert out == "", "nothing is evaluated or exported"


def test_clear_run_removes_only_the_runs_outputs(tmp_path):
    from snntd3_jax.training.run_dir import RUN_OUTPUTS, clear_run, earlier_run

    for name in RUN_OUTPUTS:
        (tmp_path / name).mkdir() if "." not in name else (tmp_path / name).write_text("old")
    (tmp_path / "mine.txt").write_text("kept")
    assert earlier_run(tmp_path) == list(RUN_OUTPUTS)
    clear_run(tmp_path)
    assert earlier_run(tmp_path) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_train_help_documents_every_option():
    result = run_cli("train.py", "--help")
    assert result.returncode == 0
    for option in ("--num-envs", "--total-steps", "--seed", "--actor", "--timesteps", "--actor-lr", "--tau",
                   "--surrogate-beta", "--out", "--resume", "--overwrite", "--sweep"):
        assert option in result.stdout
    assert "Parallel MJX environments" in result.stdout


def test_evaluate_rejects_missing_and_foreign_checkpoints(tmp_path, capsys):
    missing = run_cli("evaluate.py", "--checkpoint", str(tmp_path / "nothing"))
    assert missing.returncode == 2 and missing.stderr.strip().count("\n") == 0 and "not found" in missing.stderr
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "policy.json").write_text(json.dumps({"format": "something-else"}))
    code, _, err = main_in_process(capsys, "evaluate.py", "--checkpoint", foreign)
    assert code == 2 and err.strip().count("\n") == 0 and "not a snntd3_jax policy" in err


def test_evaluate_refuses_a_damaged_policy_in_one_line_naming_the_file(tmp_path, capsys):
    from snntd3_jax.policy.files import export_policy
    from tests.helpers import small_state

    config = tiny_config()
    policy_dir = export_policy(tmp_path / "policy", config, small_state(config, 1.0).learner.actor_params)
    target = max((p for p in (policy_dir / "actor").rglob("*") if p.is_file()), key=lambda p: p.stat().st_size)
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    code, out, err = main_in_process(capsys, "evaluate.py", "--checkpoint", policy_dir, "--episodes", 2)
    assert code == 2 and out == ""
    assert err == f"evaluate.py: error: policy damaged: {target} does not match its checksum\n", err
    # the released policy predates checksums: it loads, saying so in one line, and stays as released
    notes = []
    released = load_policy(ROOT / "checkpoints" / "reacher3d_snn", echo=notes.append)
    assert not released.verified and len(notes) == 1 and "carries no checksums" in notes[0]
    assert not (ROOT / "checkpoints" / "reacher3d_snn" / "checksums.json").exists()


def final_state(run_dir, config):
    trainer = make_train(config)
    template = jax.jit(trainer.init)(jax.random.PRNGKey(config.run.seed), config.hyperparams())
    checkpoints = RunCheckpoints(run_dir, read_only=True)
    state, meta = checkpoints.restore(template)
    checkpoints.close()
    return state, meta


@pytest.fixture(scope="module")
def straight_run(tmp_path_factory):
    """tiny_config() trained without an interruption: (run directory, config, final state)."""
    config = tiny_config()
    out = tmp_path_factory.mktemp("straight") / "run"
    run_training(config, out, echo=lambda s: None)
    return out, config, final_state(out, config)[0]


def assert_same_run(run_dir, straight_run):
    """The run in ``run_dir`` ended where the uninterrupted one did: every leaf of the final
    state, the log's figures (all but the clocks), and the actor of policy/ and policy_best/."""
    straight_dir, config, straight = straight_run
    state, meta = final_state(run_dir, config)
    assert meta["chunk"] == config.total_chunks
    for a, b in zip(jax.tree.leaves(straight), jax.tree.leaves(state)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    clocks = ("wall_s", "train_s", "env_steps_per_s", "updates_per_s")

    def figures(path):
        with open(path / "log.csv") as f:
            return [{k: v for k, v in row.items() if k not in clocks} for row in csv.DictReader(f)]

    assert figures(run_dir) == figures(straight_dir)
    for name in ("policy", "policy_best"):
        got, want = load_policy(run_dir / name, echo=pytest.fail), load_policy(straight_dir / name, echo=pytest.fail)
        for a, b in zip(jax.tree.leaves(got.params), jax.tree.leaves(want.params)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_interrupted_and_resumed_run_equals_uninterrupted(tmp_path, straight_run):
    config = straight_run[1]
    run_training(config, tmp_path / "split", echo=lambda s: None, max_chunks=1)
    assert RunCheckpoints(tmp_path / "split", read_only=True).latest_step() == 1
    resumed = run_training(config, tmp_path / "split", resume=True, echo=lambda s: None)
    assert resumed["unclocked_s"] is None  # its totals include the first process's
    assert_same_run(tmp_path / "split", straight_run)
    # and the released-policy path loads the same actor
    np.testing.assert_array_equal(
        load_policy(tmp_path / "split").params["params"]["fc1"]["kernel"],
        straight_run[2].learner.actor_params["params"]["fc1"]["kernel"],
    )


def test_a_run_killed_mid_checkpoint_resumes_from_the_last_good_one(tmp_path, straight_run):
    """SIGKILL after orbax has put checkpoint 3 in place and before its checksums: the resumed run
    finds step 3 unfinished, starts from 2 and ends as the uninterrupted run did."""
    out = tmp_path / "run"
    killed = subprocess.run([sys.executable, "-m", "tests.training._killed_writer", "train", str(out), "checksums.json"],
                            cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert killed.returncode == -9, killed.stderr[-3000:]
    assert (out / "checkpoints" / "3").is_dir() and not (out / "checkpoints" / "3" / "checksums.json").exists()
    lines = []
    run_training(straight_run[1], out, resume=True, echo=lines.append)
    said = "\n".join(lines)
    assert "checksums.json is missing (its write did not finish); skipping checkpoint 3" in said, said
    assert "moved the damaged checkpoint 3" in said and "resumed" in said and "at chunk 2" in said, said
    assert (out / "damaged_checkpoints" / "3").is_dir()
    assert_same_run(out, straight_run)


def test_a_full_disk_stops_the_run_in_one_line_and_resume_continues(tmp_path, straight_run, capsys):
    out = tmp_path / "run"
    args = [*TINY_ARGS[:TINY_ARGS.index("--total-steps")], "--total-steps", "64", *TINY_ARGS[TINY_ARGS.index("--total-steps") + 2:]]
    with DiskFull(1, only=f"{out}/checkpoints/3") as disk:
        code, _, err = main_in_process(capsys, "train.py", *args, "--out", out)
    assert disk.hit and code == 3 and err.count("\n") == 1, err
    assert err.startswith("train.py: training stopped: cannot write checkpoint 3") and "No space left on device" in err
    assert f"the last good checkpoint is chunk 2: --resume {out} continues from it" in err, err
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["1", "2"]
    assert load_policy(out / "policy_best", echo=pytest.fail).verified
    code, _, err = main_in_process(capsys, "train.py", "--resume", out)
    assert code == 0, err
    assert_same_run(out, straight_run)


def test_resume_refuses_a_run_whose_checkpoints_are_all_damaged_before_compiling(tmp_path, straight_run, capsys):
    copy = tmp_path / "run"
    shutil.copytree(straight_run[0], copy)
    steps = sorted(int(p.name) for p in (copy / "checkpoints").iterdir())
    for step in steps:
        meta = copy / "checkpoints" / str(step) / "meta" / "metadata"
        meta.write_text(meta.read_text().replace('"chunk": ', '"chunk": 1'))
    code, out, err = main_in_process(capsys, "train.py", "--resume", copy)
    assert code == 2 and err.count("\n") == 1 and "matches its checksums" in err, err
    assert all(f"skipping checkpoint {step}" in out for step in steps) and "compiled" not in out, out
    assert sorted(int(p.name) for p in (copy / "checkpoints").iterdir()) == steps  # nothing moved or removed


def test_non_finite_training_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    config = tiny_config()
    run_dir = tmp_path / "run"
    run_training(config, run_dir, echo=lambda s: None)
    good, _ = final_state(run_dir, config)
    exploding = config.replace(critic_lr=1e38, total_steps=config.run.total_steps + 64)
    with pytest.raises(TrainingDiverged, match="non-finite") as err:
        run_training(exploding, run_dir, resume=True, echo=lambda s: None)
    assert f"chunk {config.total_chunks}" in str(err.value)
    kept, meta = final_state(run_dir, config)
    assert meta["chunk"] == config.total_chunks
    for a, b in zip(jax.tree.leaves(good), jax.tree.leaves(kept)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow  # a CLI replay (28 s on two cores); the replay itself: tests/imu/test_replay.py
def test_evaluate_imu_replay_cli(trained_run, tmp_path):
    run_dir, _ = trained_run
    out = tmp_path / "imu.json"
    result = run_cli("evaluate.py", "--checkpoint", str(run_dir), "--imu", "synthetic", "--json", str(out),
                     "--plot", str(tmp_path / "imu.png"))
    assert result.returncode == 0, result.stderr
    figures = json.loads(out.read_text())
    for key in ("trials", "success_rate", "tracking_error_mm_median", "tracking_error_mm_p95",
                "exec_time_ms_median", "exec_time_ms_p95"):
        assert key in figures
    assert figures["trials"] >= 50 and (tmp_path / "imu.png").is_file()
    bad = tmp_path / "bad.csv"
    bad.write_text("index,timestamp,orientation_x\n1,abc,0.5\n")
    broken = run_cli("evaluate.py", "--checkpoint", str(run_dir), "--imu", str(bad))
    assert broken.returncode == 2 and "bad.csv" in broken.stderr and broken.stderr.strip().count("\n") == 0


RELEASED = ROOT / "checkpoints" / "reacher3d_snn"
IMU_DATA = ROOT / "tests" / "data"


def test_evaluate_imu_replays_myo_exports_without_a_rest(tmp_path, capsys):
    out = tmp_path / "myo.json"
    code, stdout, err = main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", IMU_DATA / "myo_spec_2s.csv",
                                        "--json", out)
    assert code == 0, err
    assert "units: time us (detected" in stdout and "calibration: stillest window" in stdout
    figures = json.loads(out.read_text())
    assert figures["calibration"]["mode"] == "auto:stillest" and figures["trials"] >= 1
    assert figures["orientation"] == "kalman" and figures["units"].startswith("units:")
    code, _, err = main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", IMU_DATA / "myo_capture",
                                   "--orientation", "device", "--calibration", "start:0.3", "--json", out)
    assert code == 0, err
    figures = json.loads(out.read_text())
    assert figures["orientation"] == "device" and figures["calibration"]["window_s"][0] == 0.0


def _bad_inputs(tmp_path):
    junk = tmp_path / "junk.csv"
    junk.write_bytes(bytes(range(256)) * 8)
    short = tmp_path / "short.csv"
    short.write_text("\n".join((IMU_DATA / "myo_spec_2s.csv").read_text().splitlines()[:3]) + "\n")
    return {
        "binary": ([str(junk)], "junk.csv"),
        "directory": ([str(tmp_path)], str(tmp_path)),
        "three lines": ([str(short)], "short.csv"),
        "strict rest": ([str(IMU_DATA / "myo_spec_2s.csv"), "--calibration", "rest"], "no rest period"),
        "no vqf": ([str(IMU_DATA / "myo_spec_2s.csv"), "--orientation", "vqf"], "vqf"),
    }


def test_evaluate_imu_input_errors_are_one_line(tmp_path, capsys):
    for number, (name, (args, phrase)) in enumerate(_bad_inputs(tmp_path).items()):
        if name == "no vqf" and importlib.util.find_spec("vqf") is not None:
            continue
        if number == 0:  # a real process: exit code and stderr as a shell sees them
            result = run_cli("evaluate.py", "--checkpoint", str(RELEASED), "--imu", *args)
            code, err = result.returncode, result.stderr
        else:
            code, _, err = main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", *args)
        assert code == 2, (name, err)
        assert "Traceback" not in err and err.strip().count("\n") == 0, (name, err)
        assert phrase in err and err.startswith("evaluate.py: error: "), (name, err)


def test_evaluate_imu_randomly_corrupted_files_never_trace_back(tmp_path, capsys):
    """A few of the fuzz test's corruptions through the CLI's main(): a result (0) or one line (2)."""
    from tests.imu.test_fuzz import corrupt

    rng = np.random.default_rng(7)
    base = (IMU_DATA / "myo_spec_2s.csv").read_bytes()
    for case in range(4):
        path = tmp_path / f"corrupt{case}.csv"
        path.write_bytes(corrupt(base, rng))
        code, _, err = main_in_process(capsys, "evaluate.py", "--checkpoint", RELEASED, "--imu", path)
        assert code in (0, 2), err
        if code == 2:
            assert err.strip().count("\n") == 0 and f"corrupt{case}.csv" in err


def test_train_py_ends_its_process_without_the_interpreters_teardown():
    code = ("import atexit, jax; from snntd3_jax.cli.train import exit_process; jax.devices(); "
            "atexit.register(print, 'teardown'); print('the last line', end=''); exit_process(3)")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    # the code comes through and the output written before is flushed, but no teardown ran
    assert done.returncode == 3 and done.stdout == "the last line", (done.stdout, done.stderr)


def test_a_backend_that_cannot_start_is_one_line_before_anything_compiles(tmp_path):
    # no CUDA device here: the backend started in a thread during the imports fails, and main says so
    env = {**os.environ, "JAX_PLATFORMS": "cuda"}
    done = subprocess.run([sys.executable, "train.py", *TINY_ARGS, "--out", str(tmp_path / "run")], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env=env)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr[-2000:]
    assert lines[0].startswith("train.py: error: JAX could not start its backend") and "JAX_PLATFORMS=cuda" in lines[0]
    assert not (tmp_path / "run" / "log.csv").exists()


def test_the_backend_thread_gives_the_devices_after_a_first_computation_on_them():
    import jax

    from snntd3_jax.cli.train import start_backend

    assert start_backend().result(timeout=120) == jax.devices()
