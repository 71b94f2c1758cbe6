"""benchmarks/compile_time.py, recipe_probe.py and scan_scaling.py without a GPU: levers, variants,
isolation of a bad XLA flag, the cost column, candidates that train.py accepts, and the compile-stage
attribution and chunk timing through the product's compile_programs and run driver."""

import argparse
from pathlib import Path

import pytest

from benchmarks import compile_time, recipe_probe as probe, scan_scaling
from snntd3_jax.cli import train


def test_levers_and_variants_become_flags_and_typed_overrides():
    parser = argparse.ArgumentParser()
    args = argparse.Namespace(lever=["all"], variant=["mine=--xla_gpu_autotune_level=2|time_loop=scan,share_env_step=true"],
                              set="num_envs=4,tau=0.01")
    variants = compile_time.variants_from_args(args, parser)
    names = [v[0] for v in variants]
    assert names[: len(compile_time.LEVERS)] == list(compile_time.LEVERS) and names[-1] == "mine"
    flags, overrides = dict((n, (f, o)) for n, f, o in variants)["mine"]
    assert flags == "--xla_gpu_autotune_level=2"
    assert overrides == {"num_envs": 4, "tau": 0.01, "time_loop": "scan", "share_env_step": True}
    scan = dict((n, o) for n, _, o in variants)["loops_scan"]
    assert scan["delay_loop"] == scan["time_loop"] == "scan" and scan["num_envs"] == 4
    from snntd3_jax.config import TrainConfig

    for _, lever in compile_time.LEVERS.values():  # every lever's overrides make a valid config
        TrainConfig.of(**lever)
    assert TrainConfig.of(**compile_time.LEVERS["triton_gemm"][1]).program.triton_gemm != TrainConfig().program.triton_gemm
    with pytest.raises(SystemExit, match="bad config override"):
        compile_time.parse_overrides("num_env=4")
    with pytest.raises(SystemExit, match="takes int"):
        compile_time.parse_overrides("num_envs=four")


def test_an_unknown_xla_flag_fails_its_variant_only(tmp_path):
    result = compile_time.main(["--variant", "bogus=--xla_no_such_flag_snntd3=1", "--json", str(tmp_path / "c.json")])
    (row,) = result["rows"]
    assert row["variant"] == "bogus" and "error" in row and "xla_no_such_flag_snntd3" in row["error"]
    assert (tmp_path / "c.json").is_file()


def test_table_gives_the_run_time_cost_against_the_first_variant():
    def row(name, chunk_s):
        return {"variant": name, "phase": "cold", "trace_s": {"a": 1.0}, "lower_s": {"a": 2.0},
                "compile_s": {"init": 1.0, "chunk": 2.0, "evaluate": 3.0}, "total_s": 9.0, "chunk_s": chunk_s,
                "evaluate_run_s": 0.1, "env_steps_per_s": 1e5}
    text = compile_time.render_markdown({"rows": [row("default", 1.0), row("slow", 1.25),
                                                  {"variant": "x", "phase": "cold", "error": "exit code 1"}]})
    assert "| slow | cold | 1.0 | 2.0 |" in text and "+25.0%" in text and "| x | cold | exit code 1 |" in text


def test_a_recipe_row_names_the_options_added_to_its_candidate():
    """Two runs of one candidate with and without --extra must not read alike in the table."""
    assert probe.label({"candidate": "default", "options": []}) == "default"
    assert probe.label({"candidate": "default", "options": ["--eval-actor", "online"]}) == "default + `--eval-actor online`"
    own = probe.CANDIDATES["default_256"]
    assert probe.label({"candidate": "default_256", "options": own}) == "default_256"
    assert probe.label({"candidate": "default_256", "options": own + ["--seed", "3"]}) == "default_256 + `--seed 3`"
    assert probe.label({"candidate": "gone", "options": ["--n-step", "2"]}) == "gone"  # a candidate no longer listed


def test_recipe_candidates_are_valid_train_options():
    assert "default" in probe.CANDIDATES and len(probe.CANDIDATES) >= 4
    for name, options in probe.CANDIDATES.items():
        config = train.config_from_args(train.build_parser().parse_args(options + ["--stop-success", "0.95"]))
        assert config.run.stop_success == 0.95, name
    last = train.config_from_args(train.build_parser().parse_args(probe.CANDIDATES["n3_1024_noise_ln512_norm"]))
    assert (last.env.num_envs, last.td3.n_step, last.network.critic_layer_norm, last.network.obs_normalization) == (
        1024, 3, True, True)
    assert last.td3.exploration_range and last.network.critic_hidden_sizes == (512, 512)
    replays = {}  # each transition's replays: updates per iteration x batch / envs
    for name in ("default", "replays8", "replays16", "envs2048", "batch8192", "bf16"):
        c = train.config_from_args(train.build_parser().parse_args(probe.CANDIDATES[name]))
        replays[name] = c.td3.updates_per_iter * c.td3.batch_size / c.env.num_envs
    assert replays == {"default": 8, "replays8": 8, "replays16": 16, "envs2048": 8, "batch8192": 16, "bf16": 16}
    with pytest.raises(SystemExit):
        probe.main(["--candidate", "no_such_recipe"])


def test_a_candidates_xla_flags_reach_its_process_only(monkeypatch, tmp_path):
    seen = {}

    def fake_run(cmd, env, **kwargs):  # stands in for train.py: records the environment it got
        seen[cmd[cmd.index("--out") + 1]] = env.get("XLA_FLAGS")
        return argparse.Namespace(returncode=1, stdout="", stderr="stopped by the test")

    monkeypatch.setattr(probe.subprocess, "run", fake_run)
    monkeypatch.setenv("XLA_FLAGS", "--xla_caller_flag=1")
    for name in ("n3_1024_noise", "n3_1024_noise_no_triton"):
        row = probe.run_one(name, probe.CANDIDATES[name], 0, 1.0, tmp_path, tmp_path / "cache")
        assert row["error"] == "stopped by the test"
    plain, no_triton = seen[str(tmp_path / "n3_1024_noise_seed0")], seen[str(tmp_path / "n3_1024_noise_no_triton_seed0")]
    assert plain == "--xla_caller_flag=1"
    assert no_triton == "--xla_caller_flag=1 --xla_gpu_enable_triton_gemm=false" and row["xla_flags"] == no_triton


def test_a_scan_takes_a_candidates_config_and_the_options_given_beside_it():
    options = dict(candidate=None, num_envs=None, iters_per_chunk=None, actor=None, warmup_steps=None,
                   network_precision=None)
    plain = scan_scaling.base_config(argparse.Namespace(**options))
    assert (plain.env.num_envs, plain.program.iters_per_chunk, plain.td3.n_step, plain.program.triton_gemm) == (256, 50, 1, True)
    fast = scan_scaling.base_config(argparse.Namespace(**{**options, "candidate": "fast"}))
    assert (fast.env.num_envs, fast.td3.batch_size, fast.td3.n_step, fast.program.network_precision, fast.program.triton_gemm) == (1024, 4096, 3, "default", False)
    smaller = scan_scaling.base_config(argparse.Namespace(**{**options, "candidate": "fast", "num_envs": 8}))
    assert smaller.env.num_envs == 8 and smaller.td3.batch_size == 4096 and smaller.td3.exploration_range
    with pytest.raises(SystemExit, match="unknown candidate"):
        scan_scaling.base_config(argparse.Namespace(**{**options, "candidate": "no_such_recipe"}))


def test_the_chunk_timer_leaves_the_warm_up_and_the_untimed_chunks_out():
    from benchmarks.chunk_timing import ChunkTimer, time_chunks
    from tests.helpers import fake_programs, tiny_config

    # 100 env steps a chunk, warm-up 250: chunks 1-3 start at 0, 100, 200 steps, chunk 4 at 300
    slow, fast = 0.05, 0.0
    programs, calls = fake_programs([slow, slow, slow, slow, fast])
    timer = ChunkTimer(repeats=3, untimed=1, after_steps=250)
    finished = time_chunks(programs, 0, tiny_config(total_steps=16), None, timer)
    assert len(calls) == 3 + 1 + 3 and finished.stop_reason == "timed 3 chunks"  # not the config's 16 steps
    assert len(timer.times) == 3 and max(timer.times) < slow / 2 and timer.finite
    programs, calls = fake_programs([slow, fast])
    timer = ChunkTimer(repeats=2, untimed=1)  # no warm-up to leave: one untimed chunk, then two timed
    time_chunks(programs, 0, tiny_config(), None, timer)
    assert len(calls) == 3 and len(timer.times) == 2 and max(timer.times) < slow / 2
    assert min(timer.times) <= timer.median_s <= max(timer.times)


def test_compile_events_name_each_program_as_compile_programs_lowers_it():
    """The durations JAX reports, attributed as compile_time.py's worker does, on two tiny programs
    compiled the way compile_programs compiles (traced and lowered in turn, XLA in threads)."""
    import jax
    import jax.numpy as jnp

    from snntd3_jax.training.programs import compile_concurrently

    events = compile_time.CompileEvents()
    x = jnp.ones((8, 8))
    with events:
        jax.eval_shape(lambda v: v * 2, x)  # a shape trace before the programs, as compile_programs makes
        compile_concurrently({"chunk": (jax.jit(lambda v: jnp.sin(v) @ v), (x,)), "init": (jax.jit(jnp.cos), (x,))})
    jax.jit(jnp.tanh).lower(x).compile()  # after the block: not recorded
    stages = events.by_program(("chunk", "init"))
    assert set(stages) == {"trace_s", "lower_s", "compile_s"}
    for stage in stages.values():
        assert set(stage) == {"chunk", "init"} and all(s >= 0 for s in stage.values())
    assert sum(event == compile_time.CompileEvents.LOWER for event, _, _ in events.events) == 2


@pytest.mark.slow  # compiles a four-member scan of the MJX programs (about 30 s on 2 cores)
def test_a_scan_of_tiny_members_compiles_and_times_through_the_product():
    """scan_scaling.py end to end on the CPU: compile_programs(SweepMembers(4)) and the run driver's chunks.

    Four members of tiny_config, as tests/training/test_sweep.py compiles them (one cached program)."""
    from tests.helpers import tiny_config

    base = tiny_config()
    programs, keys, hp = scan_scaling.compile_members(base, 4)
    row = scan_scaling.measure(base, 4, programs, keys, hp, repeats=2)
    assert row["members"] == 4 and row["finite"] and row["compile_s"] == programs.compile_s > 0
    iters, envs = base.program.iters_per_chunk, base.env.num_envs
    assert row["env_steps_per_s_total"] == 4 * iters * envs / row["chunk_s"]
    assert row["updates_per_s_total"] == 4 * iters * base.td3.updates_per_iter / row["chunk_s"]
    assert 0 < row["memory_per_member_mib"] < 64  # a tiny state, its replay buffer and the chunk's temporaries


def test_a_recipe_run_splits_the_process_wall_clock_at_the_runs_own(monkeypatch, tmp_path):
    import json
    import time

    def fake_run(cmd, env, **kwargs):  # stands in for train.py: 0.2 s before its run, 0.1 s of run, 0.2 s after
        time.sleep(0.2)
        start = time.time()
        time.sleep(0.1)
        summary = {"compile_s": 0.0, "train_s": 0.1, "eval_s": 0.0, "wall_s": 0.1, "env_steps": 1, "device": "cpu",
                   "last_eval": None, "first_success": None, "started_unix": start, "ended_unix": start + 0.1}
        run_dir = Path(cmd[cmd.index("--out") + 1])
        run_dir.mkdir(parents=True)
        (run_dir / "summary.json").write_text(json.dumps(summary))
        time.sleep(0.2)
        return argparse.Namespace(returncode=0, stdout="", stderr="")

    monkeypatch.setattr(probe.subprocess, "run", fake_run)
    row = probe.run_one("default", probe.CANDIDATES["default"], 0, 1.0, tmp_path, tmp_path / "cache")
    assert row["before_run_s"] == pytest.approx(0.2, abs=0.08) and row["after_run_s"] == pytest.approx(0.2, abs=0.08)
    assert row["before_run_s"] + row["run_wall_s"] + row["after_run_s"] == pytest.approx(row["process_wall_s"], abs=0.05)

