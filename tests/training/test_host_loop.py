"""The host-loop chunk (ProgramConfig.chunk_loop "host") computes what the scanned chunk does."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.helpers import tiny_config

from snntd3_jax.training.host_loop import PIECES, HostLoopChunk
from snntd3_jax.training.programs import OneDevice, SweepMembers, compile_programs, forget_compiled, program_names
from snntd3_jax.training.trainer import make_train


def test_the_host_loop_calls_collect_then_learn_per_iteration_with_fresh_sums_each_chunk():
    calls, seen = [], []

    def collect(state, sums, hp):
        calls.append("collect")
        seen.append(sums)
        return state + 1, {"episodes": sums["episodes"] + 1}

    def learn(state, totals, hp):
        calls.append("learn")
        return state * 10, totals + hp

    chunk = HostLoopChunk(collect, learn, lambda state, totals, sums: (state, totals, sums["episodes"]), iters=3,
                          zeros=(np.zeros((), np.float32), {"episodes": np.zeros((), np.float32)}))
    state, (final, totals, episodes) = chunk(jnp.int32(0), 2.0)
    assert calls == ["collect", "learn"] * 3
    assert int(state) == int(final) == 1110  # (((0 + 1) * 10 + 1) * 10 + 1) * 10
    assert float(totals) == 6.0 and float(episodes) == 3.0
    calls.clear()
    _, (_, totals, episodes) = chunk(state, 2.0)  # a second chunk starts its sums from zero again
    assert float(totals) == 6.0 and float(episodes) == 3.0
    assert all(isinstance(s["episodes"], jax.Array) for s in seen)  # the sums live on the device


def test_the_host_loop_compiles_its_pieces_in_place_of_the_chunk_and_only_on_one_device():
    assert program_names(tiny_config()) == ("chunk", "evaluate", "init")
    assert program_names(tiny_config(chunk_loop="host")) == (*PIECES, "evaluate", "init")
    config = tiny_config(chunk_loop="host")
    with pytest.raises(ValueError, match="chunk_loop 'host' runs on one device"):
        compile_programs(make_train(config), SweepMembers(2), key=jax.random.split(jax.random.PRNGKey(0), 2),
                         hp=config.hyperparams())
    with pytest.raises(ValueError, match="chunk_loop must be one of"):
        tiny_config(chunk_loop="python")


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
