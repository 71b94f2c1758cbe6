"""The env benchmarks' helpers: option sets (benchmarks/env_options.py) and the profile summary
(benchmarks/env_profile.py), without a GPU."""

import gzip
import json

import mujoco
import pytest

from benchmarks import env_options, env_profile


def test_option_sets_parse_apply_and_reject_bad_input():
    opts = env_options.parse_options("iter=3, ls=2,off=contact+limit,on=warmstart")
    model = env_options.apply_options(env_options.envs.load_model(), opts)
    assert (model.opt.iterations, model.opt.ls_iterations) == (3, 2)
    bits = mujoco.mjtDisableBit
    assert model.opt.disableflags & bits.mjDSBL_CONTACT and model.opt.disableflags & bits.mjDSBL_LIMIT
    assert not model.opt.disableflags & bits.mjDSBL_WARMSTART  # the shipped arm has it off; on= clears it
    assert env_options.describe(model) == "iterations=3 ls_iterations=2 disabled=contact+limit"
    assert env_options.parse_options("") == {}
    with pytest.raises(SystemExit, match="bad option"):
        env_options.parse_options("iterations=3")
    with pytest.raises(SystemExit, match="unknown disable flag"):
        env_options.parse_options("off=gravity")
    cg = env_options.apply_options(env_options.envs.load_model(), env_options.parse_options("solver=cg,iter=2"))
    assert cg.opt.solver == mujoco.mjtSolver.mjSOL_CG and cg.opt.iterations == 2
    assert env_options.describe(cg).startswith("solver=cg iterations=2 ")
    with pytest.raises(SystemExit, match="unknown solver"):
        env_options.parse_options("solver=lbfgs")


def test_linalg_option_builds_the_env_with_the_unrolled_cholesky():
    assert env_options.make_env(env_options.parse_options("linalg=unrolled")).unrolled_linalg
    assert not env_options.make_env(env_options.parse_options("linalg=library")).unrolled_linalg
    assert env_options.make_env({}).unrolled_linalg  # the env's default
    with pytest.raises(SystemExit, match="unknown linalg"):
        env_options.parse_options("linalg=lapack")


def test_cg_solver_option_steps_the_mjx_env():
    import jax
    import numpy as np

    env = env_options.make_env(env_options.parse_options("solver=cg"))
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    for _ in range(5):
        state = step(state, jax.numpy.array([1.0, -1.0, 0.5]))
    assert int(env.model.opt.solver) == int(mujoco.mjtSolver.mjSOL_CG)
    assert np.all(np.isfinite(np.asarray(state.obs))) and int(state.steps) == 5


def test_profile_summary_counts_only_the_device_streams(tmp_path):
    meta = [
        {"ph": "M", "name": "process_name", "pid": 1, "args": {"name": "/device:GPU:0"}},
        {"ph": "M", "name": "process_name", "pid": 2, "args": {"name": "/host:CPU"}},
        {"ph": "M", "name": "thread_name", "pid": 1, "tid": 7, "args": {"name": "Stream #14(Compute)"}},
        {"ph": "M", "name": "thread_name", "pid": 1, "tid": 8, "args": {"name": "XLA Ops"}},
    ]
    kernels = [{"ph": "X", "pid": 1, "tid": 7, "name": "loop_add_fusion", "ts": i, "dur": 2.0} for i in range(6)]
    kernels += [{"ph": "X", "pid": 1, "tid": 7, "name": "MemcpyD2H", "ts": 9, "dur": 1.0}]
    derived = [{"ph": "X", "pid": 1, "tid": 8, "name": "loop_add_fusion", "ts": 0, "dur": 12.0}]  # not a kernel
    host = [{"ph": "X", "pid": 2, "tid": 1, "name": "loop_add_fusion", "ts": 0, "dur": 50.0}]
    folder = tmp_path / "plugins" / "profile" / "run"
    folder.mkdir(parents=True)
    with gzip.open(folder / "host.trace.json.gz", "wt") as f:
        json.dump({"traceEvents": meta + kernels + derived + host}, f)
    row = env_profile.summarise(tmp_path, steps=2, wall_s=40e-6, top=3)
    assert row["kernels_per_step"] == 3.0
    assert row["kernel_us_per_step"] == 6.0
    assert row["wall_us_per_step"] == pytest.approx(20.0)
    assert row["memcpy_per_step"] == {"MemcpyD2H": 0.5}
    assert row["top_kernels"][0] == {"name": "loop_add_fusion", "calls_per_step": 3.0, "us_per_step": 6.0}
