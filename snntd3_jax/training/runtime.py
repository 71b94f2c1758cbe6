"""Process-wide JAX settings the CLIs apply before any computation."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import jax

if TYPE_CHECKING:
    from snntd3_jax.config import ProgramConfig


def default_cache_dir() -> Path:
    """Where the persistent XLA compilation cache lives (``$SNNTD3_CACHE_DIR`` or the user cache)."""
    if os.environ.get("SNNTD3_CACHE_DIR"):
        return Path(os.environ["SNNTD3_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "snntd3_jax" / "xla"


TRITON_GEMM_OFF = "--xla_gpu_enable_triton_gemm=false"


def _backend_started() -> bool:
    from jax._src import xla_bridge  # no public API says whether the backend has started

    started = getattr(xla_bridge, "backends_are_initialized", None)  # private: guard a rename
    return bool(started()) if started is not None else bool(getattr(xla_bridge, "_backends", {}))


def set_triton_gemm(enabled: bool) -> None:
    """Turns XLA's Triton GEMMs off (``enabled=False``) for this process, before JAX starts its backend.

    Raises ValueError when a GPU backend has started without the flag, since XLA reads its flags
    once; a started CPU backend has no GEMMs of Triton's, so there it is a no-op. A user's own
    ``--xla_gpu_enable_triton_gemm`` in ``$XLA_FLAGS`` (either value) is kept.
    """
    flags = os.environ.get("XLA_FLAGS", "").split()
    name = TRITON_GEMM_OFF.split("=")[0]
    if enabled or any(f.split("=")[0] == name for f in flags):
        return
    if _backend_started():
        if jax.default_backend() == "cpu":
            return
        raise ValueError(f"triton_gemm=False needs XLA_FLAGS={TRITON_GEMM_OFF} before JAX starts; "
                         "call snntd3_jax.training.runtime.configure first or set the variable")
    os.environ["XLA_FLAGS"] = " ".join([*flags, TRITON_GEMM_OFF])


def configure(matmul_precision: str = "highest", compilation_cache: bool | str | Path = True,
              triton_gemm: bool = True) -> None:
    """Sets the float32 matmul precision, XLA's Triton GEMMs and the persistent compilation cache.

    'highest' keeps float32 matmuls in full float32 on GPUs (no TF32), which MJX's
    physics and our resume-equality guarantees rely on.
    """
    set_triton_gemm(triton_gemm)
    jax.config.update("jax_default_matmul_precision", matmul_precision)
    if compilation_cache:
        path = default_cache_dir() if compilation_cache is True else Path(compilation_cache)
        try:
            path.mkdir(parents=True, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", str(path))
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        except OSError:
            pass  # a read-only home: run without the cache


def configure_for(program: ProgramConfig, compilation_cache: bool | str | Path = True) -> None:
    """``configure`` as a run of a config with this ``ProgramConfig`` needs it: its matmul
    precision and its Triton GEMMs setting, before JAX starts its backend. train.py and the
    benchmarks that compile its programs share it, so that they compile the same programs."""
    configure(program.matmul_precision, compilation_cache=compilation_cache, triton_gemm=program.triton_gemm)
