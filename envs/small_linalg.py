"""Cholesky factor and solve of small dense SPD matrices as plain arithmetic, and a switch that
puts them under MJX.

Why: MJX factors and solves with ``jax.scipy.linalg.cho_factor`` / ``cho_solve`` for a dense
model (the mass matrix in ``smooth.factor_m``/``solve_m``, the implicit integrator in
``forward.implicit``, the Newton Hessian in ``solver``). On a GPU these become cuSOLVER and
cuBLAS library calls, one batched call per matrix, which XLA runs outside its fusions and CUDA
graphs; for the arm's 3x3 matrices each call is all launch latency. Written out entry by entry
for a static ``n``, the same factor and solve are a few dozen multiplies, divisions and square
roots that XLA fuses with their neighbours, and no custom call is left.

``cho_factor`` and ``cho_solve`` here take the arguments of their ``jax.scipy.linalg``
namesakes and return the same arrays (to rounding): the factor reads only the triangle that
``lower`` names (the upper one by default), returns that triangular factor with zeros in the
other triangle, and the solve reads only the factor's triangle. A matrix that is not positive
definite gives NaNs, as the library does. Matrices larger than ``MAX_UNROLLED`` (the unrolled
code grows as n^3), complex ones, and the deprecated "batched 1D right-hand side" form of
``cho_solve`` go to the library functions.

``unrolled_cholesky()`` is the switch: while code is traced inside it, MJX's calls get these
functions. It touches nothing but the module global ``jax`` of the three MJX modules that make
those calls (``MJX_MODULES``), which it points at a view of the ``jax`` module that differs
only in ``scipy.linalg.cho_factor`` and ``scipy.linalg.cho_solve``; the ``jax`` module itself
and every other caller of ``jax.scipy.linalg`` are left alone, and the globals are put back
when the block exits, by an exception too. It acts when MJX code runs in Python, that is when
``jax.jit``/``vmap`` trace it; a function compiled outside the block keeps the library calls.
The swap is process-wide for those three modules while the block is open, so the block holds
a lock: ``unrolled_cholesky(False)`` takes the same lock without swapping, so a thread tracing
MJX with the library calls never sees another thread's swap (``Reacher3D`` traces its
``mjx.step`` in one or the other).
"""

from __future__ import annotations

import contextlib
import functools
import threading
import types
from collections.abc import Iterator

import jax
import jax.numpy as jnp
from mujoco.mjx._src import forward as _mjx_forward
from mujoco.mjx._src import smooth as _mjx_smooth
from mujoco.mjx._src import solver as _mjx_solver

MAX_UNROLLED = 6  # n^3/6 multiply-adds in the factor: 36 at n = 6, where unrolling still pays

# The MJX 3.17 modules whose code calls jax.scipy.linalg.cho_factor / cho_solve on dense models.
MJX_MODULES = (_mjx_smooth, _mjx_forward, _mjx_solver)
_SWAP_LOCK = threading.RLock()  # one swap at a time; re-entrant, so blocks nest in one thread


def _unrollable(a: jax.Array) -> bool:
    return a.ndim >= 2 and a.shape[-1] == a.shape[-2] and a.shape[-1] <= MAX_UNROLLED and not jnp.iscomplexobj(a)


def _as_inexact(a) -> jax.Array:
    a = jnp.asarray(a)
    return a if jnp.issubdtype(a.dtype, jnp.inexact) else a.astype(jnp.result_type(float))


def _square(rows: list[list[jax.Array]]) -> jax.Array:
    """(..., n, n) from n lists of n arrays of shape (...)."""
    return jnp.stack([jnp.stack(row, axis=-1) for row in rows], axis=-2)


def cho_factor(a, lower: bool = False, overwrite_a: bool = False, check_finite: bool = True) -> tuple[jax.Array, bool]:
    """``(c, lower)`` for ``a`` (..., n, n) SPD: ``a = c c^T`` with ``c`` lower triangular if
    ``lower``, else ``a = c^T c`` with ``c`` upper triangular; ``c`` is zero off its triangle."""
    del overwrite_a, check_finite  # as in jax.scipy.linalg: no meaning for immutable arrays
    a = _as_inexact(a)
    if not _unrollable(a):
        return jax.scipy.linalg.cho_factor(a, lower=lower)
    n = a.shape[-1]
    # entry (i, j), i >= j, of the symmetric matrix as read from the named triangle
    entry = (lambda i, j: a[..., i, j]) if lower else (lambda i, j: a[..., j, i])
    low = [[None] * n for _ in range(n)]  # the lower factor L, a = L L^T, by entries
    for j in range(n):
        pivot = entry(j, j)
        for k in range(j):
            pivot = pivot - low[j][k] * low[j][k]
        low[j][j] = jnp.sqrt(pivot)
        for i in range(j + 1, n):
            s = entry(i, j)
            for k in range(j):
                s = s - low[i][k] * low[j][k]
            low[i][j] = s / low[j][j]
    zero = jnp.zeros_like(a[..., 0, 0])
    if lower:
        c = _square([[low[i][j] if j <= i else zero for j in range(n)] for i in range(n)])
    else:
        c = _square([[low[j][i] if j >= i else zero for j in range(n)] for i in range(n)])
    return c, lower


def cho_solve(c_and_lower: tuple[jax.Array, bool], b, overwrite_b: bool = False, check_finite: bool = True) -> jax.Array:
    """``x`` with ``a x = b`` for ``(c, lower) = cho_factor(a)``; ``b`` (n,) gives (..., n) and
    ``b`` (..., n, k) gives (..., n, k), batch axes of ``c`` and ``b`` broadcast together."""
    del overwrite_b, check_finite
    c, lower = c_and_lower
    c, b = _as_inexact(c), _as_inexact(b)
    dtype = jnp.result_type(c, b)
    c, b = c.astype(dtype), b.astype(dtype)
    n = c.shape[-1]
    vector = b.ndim == 1
    batched_vectors = b.ndim > 1 and c.ndim == b.ndim + 1 and c.shape[-1] == b.shape[-1]  # deprecated in jax
    fits = b.ndim >= 1 and b.shape[0 if vector else -2] == n
    if not _unrollable(c) or batched_vectors or not fits:
        return jax.scipy.linalg.cho_solve((c, lower), b)
    # L (i, j), i >= j, of a = L L^T as stored in c; [..., None] lines it up with a row of b (..., k)
    low = (lambda i, j: c[..., i, j, None]) if lower else (lambda i, j: c[..., j, i, None])
    rows = b[:, None] if vector else b  # (n, 1) or (..., n, k)
    y = []  # L y = b, from the top
    for i in range(n):
        s = rows[..., i, :]
        for j in range(i):
            s = s - low(i, j) * y[j]
        y.append(s / low(i, i))
    x = [None] * n  # L^T x = y, from the bottom
    for i in reversed(range(n)):
        s = y[i]
        for j in range(i + 1, n):
            s = s - low(j, i) * x[j]
        x[i] = s / low(i, i)
    x = jnp.stack(jnp.broadcast_arrays(*x), axis=-2)  # (..., n, k)
    return x[..., 0] if vector else x


def _overlay(base: types.ModuleType, **replaced) -> types.ModuleType:
    """A module object that answers ``replaced`` names itself and every other name from ``base``."""

    class Overlay(types.ModuleType):
        def __getattr__(self, name):
            return getattr(base, name)

    view = Overlay(base.__name__, base.__doc__)
    view.__dict__.update(replaced)
    return view


@functools.cache
def _jax_with_unrolled_cholesky() -> types.ModuleType:
    """``jax`` as the MJX modules see it inside the swap; built once."""
    linalg = _overlay(jax.scipy.linalg, cho_factor=cho_factor, cho_solve=cho_solve)
    return _overlay(jax, scipy=_overlay(jax.scipy, linalg=linalg))


@contextlib.contextmanager
def unrolled_cholesky(enabled: bool = True) -> Iterator[None]:
    """While open, MJX's dense Cholesky factor and solve trace as this module's unrolled ones
    (module docstring: what it touches); the MJX modules' ``jax`` globals come back on exit.
    ``enabled=False`` only holds the lock, so MJX traced inside keeps its library calls."""
    with _SWAP_LOCK:
        saved = [(module, module.__dict__["jax"]) for module in MJX_MODULES]
        replacement = _jax_with_unrolled_cholesky() if enabled else jax  # jax: the library, also inside a swap
        try:
            for module in MJX_MODULES:
                module.jax = replacement
            yield
        finally:
            for module, original in saved:
                module.jax = original

