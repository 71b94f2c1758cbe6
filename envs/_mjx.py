"""Imports ``mujoco.mjx`` quietly.

mujoco-mjx prints "Failed to import warp" on stdout when the optional MuJoCo Warp backend is
absent; we use the JAX backend, so that line is only noise in the CLIs' output.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

__all__ = ["mjx"]
