"""The host-loop chunk (ProgramConfig.chunk_loop "host") computes what the scanned chunk does."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import tiny_config

from snntd3_jax.training import host_loop
from snntd3_jax.training.host_loop import PIECES, HostLoopChunk
from snntd3_jax.training.programs import OneDevice, SweepMembers, compile_programs, forget_compiled, program_names
from snntd3_jax.training.trainer import make_train


def test_packing_holds_the_small_leaves_as_one_array_per_dtype_and_passes_the_large_ones():
    tree = {"a": jnp.arange(6.0).reshape(2, 3), "b": (jnp.int32(7), jnp.ones(4, bool)), "c": jnp.float32(2.5),
            "big": jnp.zeros((host_loop.LARGE,), jnp.float32), "key": jax.random.key(1)}
    packing = host_loop.Packing.of(tree)
    assert len(packing.groups) == 3 and len(packing.large) == 2  # float32, int32, bool; the big leaf and the typed key
    packed, large = jax.jit(packing.packed)(tree)
    assert sorted(x.shape for x in packed) == [(1,), (4,), (7,)] and len(large) == 2
    assert [x.shape for x in packing.packed_shapes()] == [x.shape for x in packed]
    back = jax.jit(packing.unpacked)(packed, large)
    assert jax.tree.structure(back) == jax.tree.structure(tree)
    for x, y in zip(jax.tree.leaves(back), jax.tree.leaves(tree)):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
        assert x.dtype == y.dtype and x.shape == y.shape
    small, large = packing.split(tree)
    assert packing.join(small, large)["b"][0] is tree["b"][0]  # split and join move no data


def test_the_host_loop_calls_collect_then_learn_per_iteration_with_fresh_sums_each_chunk():
    calls = []

    class Trainer:  # the one method Layout reads
        @staticmethod
        def zero_sums():
            return jnp.zeros((), jnp.float32), {"episodes": jnp.zeros((), jnp.float32)}

    def pack(small, hp):
        return (small[0],), (hp,)

    def collect(packed, large, sums, hp):
        calls.append("collect")
        return (packed[0] + 1,), large, (sums[0] + jnp.array([0.0, 1.0]),)

    def learn(packed, large, sums, hp):
        calls.append("learn")
        return (packed[0] * 10,), large, (sums[0] + jnp.array([hp[0], 0.0]),)

    def finish(packed, large, sums):
        return [packed[0]], (sums[0][0], sums[0][1])

    chunk = HostLoopChunk(pack, collect, learn, finish, iters=3, trainer=Trainer())
    state, (totals, episodes) = chunk({"x": jnp.int32(0)}, jnp.float32(2.0))
    assert calls == ["collect", "learn"] * 3
    assert int(state["x"]) == 1110  # (((0 + 1) * 10 + 1) * 10 + 1) * 10
    assert float(totals) == 6.0 and float(episodes) == 3.0
    _, (totals, episodes) = chunk(state, jnp.float32(2.0))  # a second chunk starts its sums from zero again
    assert float(totals) == 6.0 and float(episodes) == 3.0


def test_the_host_loop_compiles_its_pieces_in_place_of_the_chunk_and_only_on_one_device():
    assert program_names(tiny_config()) == ("chunk", "evaluate", "init")
    assert program_names(tiny_config(chunk_loop="host")) == (*PIECES, "evaluate", "init")
    # an evaluation compiled in the background is lowered after all the others (compile_time.py labels by this order)
    assert program_names(tiny_config(eval_compile="background")) == ("chunk", "init", "evaluate")
    assert program_names(tiny_config(chunk_loop="host", eval_compile="background"))[-2:] == ("init", "evaluate")
    config = tiny_config(chunk_loop="host")
    with pytest.raises(ValueError, match="chunk_loop 'host' runs on one device"):
        compile_programs(make_train(config), SweepMembers(2), key=jax.random.split(jax.random.PRNGKey(0), 2),
                         hp=config.hyperparams())
    with pytest.raises(ValueError, match="chunk_loop must be one of"):
        tiny_config(chunk_loop="python")


def test_auto_is_the_host_loop_on_one_accelerator_and_the_scan_on_a_cpu_or_for_sweeps(monkeypatch):
    from snntd3_jax.training import programs

    auto, scan = tiny_config(), tiny_config(chunk_loop="scan")
    assert auto.program.chunk_loop == "auto"
    assert jax.default_backend() == "cpu" and not programs.host_loop_for(auto)
    monkeypatch.setattr(programs.jax, "default_backend", lambda: "gpu")
    assert programs.host_loop_for(auto) and programs.program_names(auto)[:len(PIECES)] == PIECES
    assert not programs.host_loop_for(auto, SweepMembers(2)) and not programs.host_loop_for(scan)


@pytest.mark.slow  # compiles the programs twice (about a minute on two cores)
def test_the_host_loop_chunk_equals_the_scanned_chunk():
    results = {}
    for loop in ("scan", "host"):
        forget_compiled()
        config = tiny_config(chunk_loop=loop, seed=3, n_step=3)
        key, hp = jax.random.PRNGKey(3), config.hyperparams()
        programs = compile_programs(make_train(config), OneDevice(), key=key, hp=hp, echo=lambda _: None)
        assert isinstance(programs.chunk, HostLoopChunk) == (loop == "host")
        state = programs.init(key, hp)
        metrics = []
        for _ in range(4):  # the warm-up and three chunks of updates
            state, m = programs.chunk(state, hp)
            metrics.append(jax.device_get(m))
        results[loop] = (jax.device_get(state), metrics)
    forget_compiled()
    (a, metrics_a), (b, metrics_b) = results["scan"], results["host"]
    assert int(a.env_steps) == int(b.env_steps) == 4 * 4 * 4
    assert int(a.learner.critic_updates) == int(b.learner.critic_updates) > 0
    np.testing.assert_array_equal(np.asarray(a.key), np.asarray(b.key))
    for x, y in zip(jax.tree.leaves((a.learner, a.buffer, a.env_state)), jax.tree.leaves((b.learner, b.buffer, b.env_state))):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    for m, n in zip(metrics_a, metrics_b):
        for x, y in zip(jax.tree.leaves(m), jax.tree.leaves(n)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    assert float(metrics_a[-1].critic_loss) > 0 and metrics_a[-1].finite
