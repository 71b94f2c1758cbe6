"""Running a stage's commands and stamping the JSON they leave with where and how it was made.

A stage's run function calls ``run_command`` for each command (a stage script, ``train.py``
or ``evaluate.py`` in a subprocess), which tees the output to ``out/NAME.log`` and records the
command, as a reader would type it, in ``out/commands.json``. After the stages of one
``run_all.py`` call, ``stamp`` adds a ``meta`` block to each new ``out/NAME.json``: the date,
card, CPU and versions (``machine``), those commands and the ``run_all.py`` command that
reproduces the file (``reproduce``).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import platform
import shlex
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent  # the repository
STAGE_TIMEOUT_S: dict[str, float | None] = {"s": None}  # run_all.py --stage-timeout-s


class UsageError(Exception):
    """A mistake in the command line or in a results file: one line, exit code 2."""


def load_json(path: Path):
    """The JSON value in ``path``, or None where it is missing or not JSON."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def python_command(script: str, *args) -> list[str]:
    """``python ROOT/script args...`` with this interpreter."""
    return [sys.executable, str(ROOT / script), *map(str, args)]


def shown(cmd: list[str], out: Path) -> str:
    """The command as a reader types it: ``python``, paths relative to the repository, ``DIR`` for ``out``."""
    text = " ".join(shlex.quote(str(c)) for c in cmd).replace(sys.executable, "python")
    return text.replace(str(out), "DIR").replace(str(ROOT) + "/", "")


def child_environment(extra: dict | None = None) -> dict[str, str]:
    """This process's environment with the repository first on PYTHONPATH (so that a stage script
    imports ``benchmarks`` and this checkout's ``snntd3_jax``), plus ``extra``."""
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return {**os.environ, "PYTHONPATH": path, **(extra or {})}


def _record(out: Path, name: str, command: str) -> None:
    commands = load_json(out / "commands.json") or {}
    commands.setdefault(name, []).append(command)
    (out / "commands.json").write_text(json.dumps(commands, indent=2))


def run_command(cmd: list[str], out: Path, name: str, timeout: float | None = None, env: dict | None = None) -> int:
    """Runs ``cmd`` with its output teed to ``out/name.log``; records the command for ``name``'s meta.

    Returns the exit code. ``timeout`` (or ``--stage-timeout-s``), in seconds, kills the child.
    """
    timeout = timeout or STAGE_TIMEOUT_S["s"]
    print(f"$ {shown(cmd, out)}", flush=True)
    _record(out, name, shown(cmd, out))
    start = time.perf_counter()
    with open(out / f"{name}.log", "a") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                                env=child_environment(env))
        watchdog = threading.Timer(timeout, proc.kill) if timeout else None
        if watchdog:
            watchdog.start()
        try:
            for line in proc.stdout:
                log.write(line)
                log.flush()
                if not _noise(line):
                    print(f"  {line}", end="", flush=True)
            proc.wait()
        finally:
            if watchdog:
                watchdog.cancel()
            if proc.poll() is None:  # interrupted: never leave a child holding the GPU
                proc.kill()
    if proc.returncode:
        print(f"  {name}: exit code {proc.returncode} after {time.perf_counter() - start:.0f}s", flush=True)
    return proc.returncode


def _noise(line: str) -> bool:
    return "Warning" in line or line.startswith(("  warnings.warn", "W0000", "I0000"))


def script_run(script: str, *argv, name: str) -> Callable:
    """The run function of a stage that is one command: ``{json}`` in ``argv`` becomes ``out/NAME.json``."""

    def run(args, out: Path) -> None:
        run_command(python_command(script, *(str(a).replace("{json}", str(out / f"{name}.json")) for a in argv)), out, name)
    return run


# -- the meta block ------------------------------------------------------------------------
def _probe(cmd: list[str]) -> str:
    try:
        return subprocess.run(cmd, capture_output=True, text=True, timeout=60).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def machine() -> dict[str, str]:
    """Today's date, the first JAX device's kind, the CPU and the versions of the main packages."""
    code = ("import jax, jaxlib, mujoco, flax, optax; "
            "print(jax.devices()[0].device_kind, '|', f'jax {jax.__version__}, jaxlib {jaxlib.__version__}, '"
            "f'mujoco {mujoco.__version__}, flax {flax.__version__}, optax {optax.__version__}')")
    card, _, versions = _probe([sys.executable, "-c", code]).rpartition("\n")[-1].partition(" | ")
    cpu = next((line.split(":", 1)[1].strip() for line in _probe(["lscpu"]).splitlines() if line.startswith("Model name")),
               platform.processor())
    card = card.strip() or "?"
    return {"date": dt.date.today().isoformat(), "card": "none (CPU)" if card.lower() == "cpu" else card,
            "cpu": f"{cpu}, {os.cpu_count()} cores", "versions": f"{versions}, Python {platform.python_version()}"}


def reproduce(argv: list[str], stages: list[str]) -> str:
    """The run_all command of ``stages``: this command line with ``DIR`` for --out and only those stages."""
    words, i = [], 0
    while i < len(argv):
        word = argv[i]
        if word == "--train-args":  # the rest of the line belongs to train.py
            words += argv[i:]
            break
        if word in ("--out", "--stages"):
            i += 1
            while word == "--stages" and i < len(argv) and not argv[i].startswith("-"):
                i += 1
            if word == "--out":
                i += 1
            continue
        if word not in ("--update-results", "--render-only"):
            words.append(word)
        i += 1
    tail = " ".join(shlex.quote(w) for w in words)
    return f"python benchmarks/run_all.py --out DIR --stages {' '.join(stages)} {tail}".strip()


def stamp(path: Path, stage: str, machine_meta: dict, commands: list[str], reproduced_by: list[str],
          started: float) -> bool:
    """Adds the meta block to ``path`` (a stage's JSON, rendered by ``stage``); False if this call wrote no such file.

    ``reproduced_by`` lists the run_all commands that made it (joined with ``&&``).
    """
    data = load_json(path)
    if not isinstance(data, dict) or path.stat().st_mtime < started:  # a file of an earlier command stays as it was
        print(f"  {stage}: no new {path.name}", flush=True)
        return False
    data["meta"] = {"stage": stage, **machine_meta, "commands": commands, "reproduce": " && ".join(reproduced_by)}
    path.write_text(json.dumps(data, indent=2))
    return True
