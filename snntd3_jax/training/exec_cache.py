"""A cache of compiled training programs in the user's own directory, for warm starts.

JAX's persistent compilation cache (snntd3_jax.training.runtime) skips XLA's compile on a warm start,
but every start still traces and lowers the init, chunk and evaluation programs. This cache
keeps the compiled executables themselves (``jax.experimental.serialize_executable``), so a
warm start of the same configuration loads them without tracing or lowering. It is off unless
asked for (``train.py --executable-cache``).

A serialised executable is a pickle, and unpickling can run code, so these files must never
come from anyone else. Three guards keep it to the user's own files:

* every file carries an HMAC-SHA256 of its bytes under a random key kept in the cache folder
  (``key``, readable by its owner alone); a file whose tag does not match (made with another
  key, copied in, or changed) is not unpickled but recompiled and overwritten;
* the folder, the key and the file must belong to the current user and be writable by no one
  else, or the cache is not used;
* the file name is a hash of everything the program depends on: the configuration (less its
  host section: the seed and the host loop's settings, which no program reads), the JAX and jaxlib versions, the
  backend and its devices, ``XLA_FLAGS``, and the source of this package and of ``envs``. A
  change to any of them is a miss, never a stale program.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import json
import os
import pickle
import secrets
import stat
from pathlib import Path
from typing import Any

import jax
import jaxlib
from jax.experimental import serialize_executable

from snntd3_jax.config import STATIC, TRACED, TrainConfig

_TAG_BYTES = 32
_PACKAGE = Path(__file__).resolve().parents[1]
_SOURCES = (_PACKAGE, _PACKAGE.parent / "envs")  # this package and the env it traces


def default_dir() -> Path:
    """``executables`` inside the persistent XLA cache's folder (``$SNNTD3_CACHE_DIR`` moves both),
    so that a new, empty cache folder means a cold start for both."""
    from snntd3_jax.training.runtime import default_cache_dir

    return default_cache_dir() / "executables"


@functools.lru_cache(maxsize=1)  # read once per process: the source does not change under a run
def _source_hash() -> str:
    digest = hashlib.sha256()
    for folder in _SOURCES:
        for path in sorted(p for p in folder.rglob("*") if p.suffix in (".py", ".xml") and p.is_file()):
            digest.update(path.relative_to(folder.parent).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def fingerprint(config: TrainConfig, program: str) -> str:
    """The hash naming ``program``'s file for ``config`` on this backend, JAX and source."""
    fields = {role: config.fields_with_role(role) for role in (STATIC, TRACED)}  # the host section reaches no program
    devices = [d.device_kind for d in jax.local_devices()]
    parts = {"program": program, "config": fields, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
             "backend": jax.default_backend(), "devices": devices, "xla_flags": os.environ.get("XLA_FLAGS", ""),
             "matmul_precision": str(jax.config.jax_default_matmul_precision), "source": _source_hash()}
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _prime_custom_calls() -> None:
    """Readies the linear-algebra kernels that programs call outside XLA, as lowering would.

    JAX sets up its CPU LAPACK kernels only when it lowers a program that uses them; a program
    loaded without lowering would call them unset and crash. Lowering (not compiling) one
    small Cholesky factorisation and triangular solve does that set-up; on a GPU the solver
    kernels are registered when JAX is imported.
    """
    import jax.numpy as jnp
    import jax.scipy.linalg as jsl

    jax.jit(lambda a: jsl.solve_triangular(jnp.linalg.cholesky(a), a, lower=True)).lower(jnp.eye(2))


def _private(path: Path) -> bool:
    """Owned by this user and writable by no one else."""
    info = path.stat()
    return info.st_uid == os.getuid() and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


class ExecutableCache:
    """Compiled programs by name, stored in ``directory`` (created readable by its owner only)."""

    def __init__(self, directory: str | Path | None = None):
        self.directory = Path(directory) if directory is not None else default_dir()
        self.directory.mkdir(parents=True, exist_ok=True, mode=0o700)
        key_path = self.directory / "key"
        if not key_path.exists():
            fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as f:
                f.write(secrets.token_bytes(32))
        if not (_private(self.directory) and _private(key_path)):
            raise PermissionError(f"{self.directory}: the executable cache must belong to this user and be writable "
                                  "by no one else; not using it")
        self._key = key_path.read_bytes()
        self._primed = False

    def _path(self, config: TrainConfig, program: str) -> Path:
        return self.directory / f"{program}-{fingerprint(config, program)}.bin"

    def load(self, config: TrainConfig, program: str) -> Any | None:
        """The compiled ``program`` for ``config``, or None (absent, not this user's, or not signed by its key)."""
        path = self._path(config, program)
        try:
            if not _private(path):
                return None
            blob = path.read_bytes()
        except OSError:
            return None
        tag, body = blob[:_TAG_BYTES], blob[_TAG_BYTES:]
        if not hmac.compare_digest(tag, hmac.new(self._key, body, hashlib.sha256).digest()):
            return None  # never unpickled: not written with this cache's key
        if not self._primed:
            _prime_custom_calls()
            self._primed = True
        try:
            payload, in_tree, out_tree = pickle.loads(body)
            return serialize_executable.deserialize_and_load(payload, in_tree, out_tree)
        except Exception:  # a program this JAX cannot load any more: compile it again
            return None

    def store(self, config: TrainConfig, program: str, compiled) -> None:
        """Writes ``compiled`` (a ``jax.stages.Compiled``), signed, atomically, readable by its owner only."""
        body = pickle.dumps(serialize_executable.serialize(compiled))
        blob = hmac.new(self._key, body, hashlib.sha256).digest() + body
        path = self._path(config, program)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
