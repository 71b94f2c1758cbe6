"""The executable cache: round trip, what it refuses to unpickle, what its key depends on, a warm run."""

import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import tiny_config  # noqa: E402

from snntd3_jax.training import exec_cache  # noqa: E402
from snntd3_jax.training.exec_cache import ExecutableCache, fingerprint  # noqa: E402

from tests.helpers import ROOT


def compiled_program():
    return jax.jit(lambda x, y: (jnp.sin(x) @ y, x.sum())).lower(jnp.ones((3, 3)), jnp.ones((3, 2))).compile()


def test_round_trip_gives_the_same_program_in_private_files(tmp_path):
    cache = ExecutableCache(tmp_path / "cache")
    config = tiny_config()
    assert cache.load(config, "chunk") is None
    cache.store(config, "chunk", compiled_program())
    loaded = cache.load(config, "chunk")
    x, y = jnp.arange(9.0).reshape(3, 3), jnp.ones((3, 2))
    for got, want in zip(loaded(x, y), compiled_program()(x, y)):
        np.testing.assert_array_equal(got, want)
    files = [p for p in (tmp_path / "cache").iterdir() if p.name != "key"]
    assert len(files) == 1 and files[0].stat().st_mode & 0o777 == 0o600
    assert (tmp_path / "cache" / "key").stat().st_mode & 0o777 == 0o600


def test_files_not_signed_with_this_key_are_never_unpickled(tmp_path, monkeypatch):
    config = tiny_config()
    mine, theirs = ExecutableCache(tmp_path / "mine"), ExecutableCache(tmp_path / "theirs")
    theirs.store(config, "chunk", compiled_program())
    (path,) = [p for p in (tmp_path / "theirs").iterdir() if p.name != "key"]
    target = tmp_path / "mine" / path.name  # same program, same name: only the key differs
    target.write_bytes(path.read_bytes())
    target.chmod(0o600)

    def refuse(*args, **kwargs):
        raise AssertionError("unpickled a file the cache did not sign")

    monkeypatch.setattr(exec_cache.pickle, "loads", refuse)
    assert mine.load(config, "chunk") is None
    mine_own = ExecutableCache(tmp_path / "mine")
    monkeypatch.undo()
    mine_own.store(config, "chunk", compiled_program())
    blob = bytearray(target.read_bytes())
    blob[-1] ^= 0xFF  # one flipped bit in a file it wrote itself
    target.write_bytes(bytes(blob))
    monkeypatch.setattr(exec_cache.pickle, "loads", refuse)
    assert mine_own.load(config, "chunk") is None


def test_a_folder_others_can_write_is_refused(tmp_path):
    folder = tmp_path / "shared"
    folder.mkdir()
    folder.chmod(0o777)
    with pytest.raises(PermissionError, match="writable by no one else"):
        ExecutableCache(folder)


def test_the_file_name_follows_what_the_program_depends_on(monkeypatch):
    config = tiny_config()
    same = fingerprint(config, "chunk")
    assert fingerprint(config.replace(seed=7, stop_success=0.9, time_budget_s=5.0), "chunk") == same
    assert fingerprint(config.replace(hidden=32), "chunk") != same
    assert fingerprint(config.replace(actor_lr=3e-4), "chunk") != same
    assert fingerprint(config, "evaluate") != same
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=false")
    assert fingerprint(config, "chunk") != same


@pytest.mark.slow
@pytest.mark.parametrize("chunk_loop, programs", [("scan", 3), ("host", 6)])  # host: four pieces for the chunk
def test_a_warm_start_in_a_new_process_loads_the_programs_and_trains_the_same(tmp_path, chunk_loop, programs):
    """train.py twice, each in its own process (where nothing was lowered before the load; XLA's
    CPU runtime cannot hold a loaded program beside the one it was compiled from)."""
    tiny = ["--preset", "design", "--num-envs", "4", "--hidden", "16", "--timesteps", "2", "--batch-size", "16", "--updates-per-iter", "2",
            "--buffer-size", "256", "--warmup-steps", "16", "--iters-per-chunk", "4", "--total-steps", "48",
            "--eval-every", "1", "--eval-episodes", "4", "--checkpoint-every", "0", "--episode-length", "20",
            "--chunk-loop", chunk_loop]
    env = {**os.environ, "SNNTD3_CACHE_DIR": str(tmp_path / "xla"), "JAX_PLATFORMS": "cpu"}
    runs = []
    for name, seed in (("cold", "1"), ("warm", "1")):
        done = subprocess.run([sys.executable, str(ROOT / "train.py"), *tiny, "--seed", seed, "--out", str(tmp_path / name),
                               "--executable-cache"], env=env, cwd=ROOT, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        runs.append((done.stdout, json.loads((tmp_path / name / "summary.json").read_text())))
    (cold_out, cold), (warm_out, warm) = runs
    assert "loaded the compiled programs" not in cold_out and "loaded the compiled programs" in warm_out
    assert len(list((tmp_path / "xla" / "executables").glob("*.bin"))) == programs
    # the loaded programs compute what the compiled ones did: the same seed gives the same run
    assert warm["env_steps"] == cold["env_steps"] and np.isfinite(warm["last_eval"]["return_mean"])
    same = ("return_mean", "reached_rate", "held_rate", "final_distance_mm_median")
    assert {k: warm["last_eval"][k] for k in same} == {k: cold["last_eval"][k] for k in same}


def test_each_cache_folder_has_its_own_executables(tmp_path, monkeypatch):
    """Two empty SNNTD3_CACHE_DIR folders side by side must not share compiled programs."""
    from snntd3_jax.training.exec_cache import default_dir

    monkeypatch.setenv("SNNTD3_CACHE_DIR", str(tmp_path / "a"))
    first = default_dir()
    monkeypatch.setenv("SNNTD3_CACHE_DIR", str(tmp_path / "b"))
    assert default_dir() != first and default_dir().is_relative_to(tmp_path / "b")
