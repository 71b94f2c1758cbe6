"""Process-wide JAX settings the CLIs apply before any computation."""

from __future__ import annotations

import os
from pathlib import Path

import jax


def default_cache_dir() -> Path:
    """Where the persistent XLA compilation cache lives (``$SNNTD3_CACHE_DIR`` or the user cache)."""
    if os.environ.get("SNNTD3_CACHE_DIR"):
        return Path(os.environ["SNNTD3_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "snntd3_jax" / "xla"


def configure(matmul_precision: str = "highest", compilation_cache: bool | str | Path = True) -> None:
    """Sets the float32 matmul precision and enables the persistent compilation cache.

    'highest' keeps float32 matmuls in full float32 on GPUs (no TF32), which MJX's
    physics and our resume-equality guarantees rely on.
    """
    jax.config.update("jax_default_matmul_precision", matmul_precision)
    if compilation_cache:
        path = default_cache_dir() if compilation_cache is True else Path(compilation_cache)
        try:
            path.mkdir(parents=True, exist_ok=True)
            jax.config.update("jax_compilation_cache_dir", str(path))
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        except OSError:
            pass  # a read-only home: run without the cache
