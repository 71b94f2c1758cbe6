"""benchmarks/compile_time.py and benchmarks/recipe_probe.py without a GPU: levers, variants,
isolation of a bad XLA flag, the cost column, and candidates that train.py accepts."""

import argparse
import importlib
from pathlib import Path

import pytest

from tests.helpers import ROOT


@pytest.fixture
def compile_time(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    return importlib.import_module("compile_time")


def test_levers_and_variants_become_flags_and_typed_overrides(compile_time):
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
    with pytest.raises(SystemExit, match="bad config override"):
        compile_time.parse_overrides("num_env=4")
    with pytest.raises(SystemExit, match="takes int"):
        compile_time.parse_overrides("num_envs=four")


def test_an_unknown_xla_flag_fails_its_variant_only(compile_time, tmp_path):
    result = compile_time.main(["--variant", "bogus=--xla_no_such_flag_snntd3=1", "--json", str(tmp_path / "c.json")])
    (row,) = result["rows"]
    assert row["variant"] == "bogus" and "error" in row and "xla_no_such_flag_snntd3" in row["error"]
    assert (tmp_path / "c.json").is_file()


def test_table_gives_the_run_time_cost_against_the_first_variant(compile_time):
    def row(name, chunk_s):
        return {"variant": name, "phase": "cold", "trace_s": {"a": 1.0}, "lower_s": {"a": 2.0},
                "compile_s": {"init": 1.0, "chunk": 2.0, "evaluate": 3.0}, "total_s": 9.0, "chunk_s": chunk_s,
                "evaluate_run_s": 0.1, "env_steps_per_s": 1e5}
    text = compile_time.render_markdown({"rows": [row("default", 1.0), row("slow", 1.25),
                                                  {"variant": "x", "phase": "cold", "error": "exit code 1"}]})
    assert "| slow | cold | 1.0 | 2.0 |" in text and "+25.0%" in text and "| x | cold | exit code 1 |" in text


def test_recipe_candidates_are_valid_train_options(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    monkeypatch.syspath_prepend(str(ROOT))
    probe = importlib.import_module("recipe_probe")
    train = importlib.import_module("train")
    assert "default" in probe.CANDIDATES and len(probe.CANDIDATES) >= 4
    for name, options in probe.CANDIDATES.items():
        config = train.config_from_args(train.build_parser().parse_args(options + ["--stop-success", "0.95"]))
        assert config.run.stop_success == 0.95, name
    last = train.config_from_args(train.build_parser().parse_args(probe.CANDIDATES["n3_1024_noise_ln512_norm"]))
    assert (last.num_envs, last.n_step, last.critic_layer_norm, last.obs_normalization) == (1024, 3, True, True)
    assert last.exploration_range and last.critic_hidden_sizes == (512, 512)
    with pytest.raises(SystemExit):
        probe.main(["--candidate", "no_such_recipe"])


def test_a_candidates_xla_flags_reach_its_process_only(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    probe = importlib.import_module("recipe_probe")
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


def test_a_scan_takes_a_candidates_config_and_the_options_given_beside_it(monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    scan = importlib.import_module("scan_scaling")
    options = dict(candidate=None, num_envs=None, iters_per_chunk=None, actor=None, warmup_steps=None,
                   network_precision=None)
    plain = scan.base_config(argparse.Namespace(**options))
    assert (plain.env.num_envs, plain.program.iters_per_chunk, plain.td3.n_step, plain.program.triton_gemm) == (256, 50, 1, True)
    fast = scan.base_config(argparse.Namespace(**{**options, "candidate": "fast"}))
    assert (fast.env.num_envs, fast.td3.batch_size, fast.td3.n_step, fast.program.network_precision, fast.program.triton_gemm) == (1024, 4096, 3, "default", False)
    smaller = scan.base_config(argparse.Namespace(**{**options, "candidate": "fast", "num_envs": 8}))
    assert smaller.env.num_envs == 8 and smaller.td3.batch_size == 4096 and smaller.td3.exploration_range
    with pytest.raises(SystemExit, match="unknown candidate"):
        scan.base_config(argparse.Namespace(**{**options, "candidate": "no_such_recipe"}))
