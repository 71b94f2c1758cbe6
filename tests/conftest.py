"""Shared test settings: CPU-sized, float32 matmuls, offscreen rendering."""

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
# XLA's backend optimisation off: compiling the MJX programs is most of the suite's time on a CPU,
# and at level 0 it takes about 40% less (tests/envs/test_target_motion.py with training/test_trainer_compile_options.py:
# 226 s -> 135 s on 2 cores). Every comparison in the tests compiles both of its sides this way.
_flags = os.environ.get("XLA_FLAGS", "").split()
for _flag in ("--xla_cpu_multi_thread_eigen=true", "--xla_backend_optimization_level=0"):
    if not any(f.split("=")[0] == _flag.split("=")[0] for f in _flags):  # a flag the user set wins
        _flags.append(_flag)
os.environ["XLA_FLAGS"] = " ".join(_flags)

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_default_matmul_precision", "highest")
# Many tests compile the same tiny programs; a persistent cache for the session compiles each
# once. pytest loads this file before it starts its worker processes, which inherit the folder
# through the environment and so share it.
if "SNNTD3_TEST_XLA_CACHE" not in os.environ:
    os.environ["SNNTD3_TEST_XLA_CACHE"] = tempfile.mkdtemp(prefix="snntd3_test_xla_")
jax.config.update("jax_compilation_cache_dir", os.environ["SNNTD3_TEST_XLA_CACHE"])
os.environ.setdefault("SNNTD3_CACHE_DIR", os.environ["SNNTD3_TEST_XLA_CACHE"])  # the CLIs' runs, not ~/.cache
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)


@pytest.fixture(scope="session")
def mjx_env():
    import envs

    return envs.Reacher3D()
