"""envs/small_linalg.py: the unrolled Cholesky against jax.scipy.linalg, the switch that puts it
under MJX, and the arm stepped with it against the arm stepped without."""

import re
import threading
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import small_linalg

LIBRARY_OPS = re.compile(r"cholesky|potrf|trsm|triangular_solve", re.IGNORECASE)


def _spd(rng, batch, n):
    g = rng.normal(size=(batch, n, n)).astype(np.float32)
    return g @ g.transpose(0, 2, 1) + n * np.eye(n, dtype=np.float32)


def _library_ops(lowered_text: str) -> set[str]:
    return set(LIBRARY_OPS.findall(lowered_text))


@pytest.mark.parametrize("n", range(1, 7))
@pytest.mark.parametrize("lower", [False, True])
def test_factor_and_solve_match_jax_scipy_under_vmap_and_jit(n, lower):
    rng = np.random.default_rng(n)
    a = _spd(rng, 8, n)
    b_vector = rng.normal(size=(8, n)).astype(np.float32)
    b_matrix = rng.normal(size=(8, n, 2)).astype(np.float32)

    def solve_with(linalg):
        def one(a, bv, bm):
            c = linalg.cho_factor(a, lower=lower)
            return c[0], linalg.cho_solve(c, bv), linalg.cho_solve(c, bm)
        return jax.jit(jax.vmap(one))(a, b_vector, b_matrix)

    ours, theirs = solve_with(small_linalg), solve_with(jax.scipy.linalg)
    for got, want in zip(ours, theirs):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
    c = np.asarray(ours[0][0])
    assert np.all((np.triu(c, 1) if lower else np.tril(c, -1)) == 0)  # the other triangle is zero
    # batch axes without vmap, and the solve reading only its triangle
    c, flag = small_linalg.cho_factor(a, lower=lower)
    assert flag is lower and c.shape == a.shape
    other = jnp.where(jnp.triu(jnp.ones((n, n), bool), 1) if lower else jnp.tril(jnp.ones((n, n), bool), -1), 7.0, c)
    np.testing.assert_allclose(small_linalg.cho_solve((other, lower), b_matrix), theirs[2], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(a @ small_linalg.cho_solve((c, lower), b_matrix), b_matrix, rtol=1e-4, atol=1e-4)


def test_large_or_indefinite_matrices():
    rng = np.random.default_rng(0)
    a = _spd(rng, 2, small_linalg.MAX_UNROLLED + 1)[0]
    text = jax.jit(lambda a: small_linalg.cho_factor(a)[0]).lower(a).as_text()
    assert _library_ops(text)  # past MAX_UNROLLED the library does it
    np.testing.assert_allclose(small_linalg.cho_factor(a)[0], jax.scipy.linalg.cho_factor(a)[0])
    indefinite = np.diag(np.float32([1.0, -1.0, 2.0]))
    assert np.isnan(np.asarray(small_linalg.cho_factor(indefinite)[0])).any()
    assert np.isnan(np.asarray(jax.scipy.linalg.cho_factor(indefinite)[0])).any()


def test_switch_scopes_to_mjx_and_restores_after_an_exception():
    original = jax.scipy.linalg.cho_factor
    with pytest.raises(RuntimeError, match="inside"):
        with small_linalg.unrolled_cholesky():
            for module in small_linalg.MJX_MODULES:
                assert module.jax.scipy.linalg.cho_factor is small_linalg.cho_factor
                assert module.jax.scipy.linalg.cho_solve is small_linalg.cho_solve
                assert module.jax.vmap is jax.vmap  # the rest of jax as it was
            assert jax.scipy.linalg.cho_factor is original  # nothing outside MJX sees it
            raise RuntimeError("inside")
    assert all(module.jax is jax for module in small_linalg.MJX_MODULES)
    assert jax.scipy.linalg.cho_factor is original


def test_switch_is_one_thread_at_a_time_and_nests():
    """Threads tracing with and without the swap each see only their own choice."""
    seen = {True: [], False: []}

    def trace(enabled):
        for _ in range(200):
            with small_linalg.unrolled_cholesky(enabled):
                time.sleep(0)  # let the other thread run while the block is open
                seen[enabled].append(all(m.jax.scipy.linalg.cho_factor is small_linalg.cho_factor
                                         for m in small_linalg.MJX_MODULES))

    threads = [threading.Thread(target=trace, args=(enabled,)) for enabled in (True, False)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(seen[True]) and not any(seen[False])
    with small_linalg.unrolled_cholesky():
        with small_linalg.unrolled_cholesky(False):  # the library inside a swap
            assert all(m.jax is jax for m in small_linalg.MJX_MODULES)
        assert all(m.jax.scipy.linalg.cho_factor is small_linalg.cho_factor for m in small_linalg.MJX_MODULES)
    assert all(m.jax is jax for m in small_linalg.MJX_MODULES)


def test_mjx_step_lowers_without_library_calls_with_the_option():
    def lowered(env):
        state = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
        return jax.jit(jax.vmap(env.step)).lower(state, jnp.zeros((4, 3))).as_text()

    assert _library_ops(lowered(envs.Reacher3D(unrolled_linalg=False)))  # e.g. lapack_spotrf_ffi, lapack_strsm_ffi on a CPU
    assert not _library_ops(lowered(envs.Reacher3D()))  # the default
    assert all(module.jax is jax for module in small_linalg.MJX_MODULES)


@pytest.mark.slow
def test_rollouts_agree_with_and_without_the_option():
    num_envs, steps = 16, 200
    keys = jax.random.split(jax.random.PRNGKey(3), num_envs)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (steps, num_envs, 3), minval=-1.0, maxval=1.0)

    def rollout(env):
        def body(state, action):
            state = jax.vmap(env.step)(state, action)
            return state, (state.data.qpos, state.data.qvel)
        return jax.jit(lambda s: jax.lax.scan(body, s, actions)[1])(jax.vmap(env.reset)(keys))

    (qpos, qvel), (qpos_u, qvel_u) = rollout(envs.Reacher3D(unrolled_linalg=False)), rollout(envs.Reacher3D())
    assert np.abs(np.asarray(qpos[-1] - qpos[0])).max() > 0.5  # the arm moved
    # Measured on a CPU, 5 seeds of 32 envs x 200 steps: at most 7.2e-7 rad in qpos (1-3 float32
    # ulps at |qpos| ~ 1-3 rad) and 2.7e-5 rad/s in qvel (|qvel| up to 3.6 rad/s). The bounds
    # leave a 14x and 37x margin for other CPUs and XLA versions, and are 100x below what a real
    # change of physics does here: solver=cg or iter=2 moves qpos by 1.0e-3 rad in these 200 steps.
    np.testing.assert_allclose(qpos_u, qpos, rtol=0, atol=1e-5)
    np.testing.assert_allclose(qvel_u, qvel, rtol=0, atol=1e-3)
