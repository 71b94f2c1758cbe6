"""The compiled programs of a training run, for one device, a mesh of devices or sweep members.

``compile_programs(trainer, placement)`` traces the trainer's pure functions and compiles
them ahead of time into ``Programs``: ``init(key, hp) -> state``, ``chunk(state, hp) ->
(state, metrics)`` (donating the state) and ``evaluate(actor_params, key, hp) -> EvalMetrics``.
With ``ProgramConfig.chunk_loop`` "host" (or "auto", the default, on one GPU) the chunk is
compiled as smaller programs that the host calls per iteration, with a packing step before and
after (snntd3_jax.training.host_loop); it is called the same way. The placement says where the
state lives:

* ``OneDevice()``: the default device; the executable cache can hold these programs;
* ``DeviceMesh(mesh)``: the envs split over the mesh's devices and, by default, each replayed
  batch too, so that the gradients are averaged across devices (docs/multi_gpu.md);
* ``SweepMembers(n)``: ``n`` members of a sweep as one vmapped program (keys and
  hyperparameters stacked), optionally one member per device of a mesh.

Each program's XLA compile starts in a thread as soon as it is lowered (chunk first, the
longest), so the next one is traced while the first compiles; XLA releases the GIL. On one
device with an accelerator the evaluation is traced and compiled in a background thread once
the others are lowered (``ProgramConfig.eval_compile``, "auto"): training starts without it,
and the first evaluation, which comes after the first chunks, waits for it if it must. On a
CPU it compiles with the others, since a background compile would take the cores that train.
A process keeps what it compiled: a second ``compile_programs`` for a config that differs only in traced
or host fields (``TrainConfig.program_identity``), the same placement and the same JAX settings
returns the programs compiled first, with ``reused`` set (a notebook's second run, a benchmark's
second seed, the tests' many tiny runs).
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Callable

import jax
from jax.sharding import Mesh

from snntd3_jax.training import host_loop, sharding
from snntd3_jax.training.trainer import Trainer, make_train

PROGRAMS = ("chunk", "evaluate", "init")  # in the order they are compiled


@dataclasses.dataclass(frozen=True)
class OneDevice:
    """The state on the default device."""

    members: int = 0  # no member axis


@dataclasses.dataclass(frozen=True)
class DeviceMesh:
    """The envs (and, with ``data_parallel``, each replayed batch) split over ``mesh``; the replay
    buffer ``replicated`` or ``sharded`` along its capacity (snntd3_jax.training.sharding)."""

    mesh: Mesh
    buffer: str = "replicated"
    data_parallel: bool = True
    members: int = 0


@dataclasses.dataclass(frozen=True)
class SweepMembers:
    """``members`` sweep members as one vmapped program; with ``mesh``, one member per device."""

    members: int
    mesh: Mesh | None = None


Placement = OneDevice | DeviceMesh | SweepMembers


@dataclasses.dataclass
class Programs:
    """The three compiled programs and what they were compiled for."""

    trainer: Trainer  # the functions they were traced from
    placement: Placement
    init: Callable[..., Any]
    chunk: Callable[..., Any]
    evaluate: Callable[..., Any]
    compile_s: float
    state_shardings: Any = None  # DeviceMesh: where each leaf of the state lives
    from_cache: bool = False  # loaded from the executable cache on disk
    reused: bool = False  # compiled earlier in this process

    def place(self, state):
        """A state (e.g. restored on the host) placed where ``chunk`` expects it."""
        if self.state_shardings is None:
            return state
        return sharding.shard_state(state, self.state_shardings)


def compile_programs(trainer: Trainer, placement: Placement = OneDevice(), *, key: jax.Array, hp,
                     cache=None, echo: Callable[[str], None] = print) -> Programs:
    """Compiles ``trainer``'s init, chunk and evaluation programs for ``placement``.

    ``key`` and ``hp`` are examples of the programs' arguments (stacked over members for
    ``SweepMembers``). ``cache`` (an ``exec_cache.ExecutableCache``) serves ``OneDevice``
    programs from disk when it has all three and stores them when it has not.
    """
    if trainer.config.program.chunk_loop == "host" and not isinstance(placement, OneDevice):
        raise ValueError(f"chunk_loop 'host' runs on one device; use chunk_loop 'scan' for {type(placement).__name__}")
    identity = _identity(trainer, placement)
    if identity is not None and identity in _COMPILED:
        return dataclasses.replace(_COMPILED[identity], compile_s=0.0, from_cache=False, reused=True)
    if isinstance(placement, SweepMembers):
        programs = _members(trainer, placement, key, hp)
    elif isinstance(placement, DeviceMesh):
        programs = _mesh(trainer, placement, key, hp)
    else:
        programs = _one_device(trainer, placement, key, hp, cache, echo)
    if identity is not None:
        _COMPILED[identity] = programs
    return programs


_COMPILED: dict[tuple, Programs] = {}  # what this process compiled, by what the programs depend on


def forget_compiled() -> None:
    """Drops the programs this process kept, so that the next ``compile_programs`` compiles anew."""
    _COMPILED.clear()


def _identity(trainer: Trainer, placement: Placement) -> tuple | None:
    """What the programs depend on, or None when that cannot be told (a trainer given its own env)."""
    if trainer.given_env is not None or trainer.td3.batch_sharding is not None:
        return None
    return (trainer.config.program_identity(), placement, jax.default_backend(),
            str(jax.config.jax_default_matmul_precision), os.environ.get("XLA_FLAGS", ""))


def host_loop_for(config, placement: Placement = OneDevice()) -> bool:
    """Whether ``config``'s chunk runs as host-loop pieces on ``placement`` (``ProgramConfig.chunk_loop``:
    "host"; "auto" on one device of a backend other than the CPU)."""
    mode = config.program.chunk_loop
    return mode == "host" or (mode == "auto" and isinstance(placement, OneDevice) and jax.default_backend() != "cpu")


def program_names(config) -> tuple[str, ...]:
    """The programs ``compile_programs`` compiles for ``config`` on one device, in the order they are
    lowered: the chunk (or, for a host-loop chunk, its pieces), the evaluation, init; an evaluation
    compiled in the background (``in_background``) after all the others."""
    chunk = tuple(host_loop.PIECES) if host_loop_for(config) else ("chunk",)
    return chunk + (("init", "evaluate") if in_background(config.program.eval_compile) else PROGRAMS[1:])


def _one_device(trainer, placement, key, hp, cache, echo) -> Programs:
    config = trainer.config
    names = program_names(config)
    if cache is not None:
        start = time.perf_counter()
        loaded = {name: cache.load(config, name) for name in names}
        if all(program is not None for program in loaded.values()):
            echo(f"loaded the compiled programs from the executable cache {cache.directory}")
            return Programs(trainer, placement, **_assembled(trainer, loaded), compile_s=time.perf_counter() - start,
                            from_cache=True)  # a host-loop chunk finds its layout in the first state it is given
    state = jax.eval_shape(trainer.init, key, hp)
    background = ("evaluate",) if in_background(config.program.eval_compile) else ()
    layout = None
    if host_loop_for(config, placement):
        layout = host_loop.Layout.of(trainer, state, hp)
        args = host_loop.example_args(trainer, layout, state, hp)
        # keep_unused: a program whose unused arguments were pruned is called through a slower path
        chunk = {name: (jax.jit(fn, donate_argnums=donated, keep_unused=True), args[name])
                 for name, (fn, donated) in host_loop.pieces(trainer, layout).items()}
    else:
        chunk = {"chunk": (jax.jit(trainer.chunk, donate_argnums=(0,)), (state, hp))}
    compiled, seconds = compile_concurrently({
        **chunk,
        "evaluate": (jax.jit(_evaluation(trainer)), (state.learner.actor_params, key, hp)),
        "init": (jax.jit(trainer.init), (key, hp)),
    }, background=background)
    if cache is not None:
        def store(name: str, program) -> None:
            try:
                cache.store(config, name, program)
            except (OSError, TypeError, ValueError) as err:  # a full disk, or a backend that cannot serialise
                echo(f"executable cache: {name} not written: {err}")

        for name, program in compiled.items():
            if isinstance(program, BackgroundProgram):
                program.on_ready = functools.partial(store, name)  # once the first call has it
            else:
                store(name, program)
    return Programs(trainer, placement, **_assembled(trainer, compiled, layout), compile_s=seconds)


def _assembled(trainer: Trainer, compiled: dict[str, Any], layout: host_loop.Layout | None = None) -> dict[str, Any]:
    """``{init, chunk, evaluate}`` from the compiled programs by name (a host-loop chunk from its pieces)."""
    if "chunk" in compiled:
        return {name: compiled[name] for name in PROGRAMS}
    chunk = host_loop.HostLoopChunk(*(compiled[name] for name in host_loop.PIECES),
                                    iters=trainer.config.program.iters_per_chunk, trainer=trainer, layout=layout)
    return {"chunk": chunk, "evaluate": compiled["evaluate"], "init": compiled["init"]}


def _mesh(trainer, placement: DeviceMesh, key, hp) -> Programs:
    mesh, config = placement.mesh, trainer.config
    devices = mesh.devices.size
    if placement.data_parallel:
        if config.td3.batch_size % devices:
            raise ValueError(f"batch_size ({config.td3.batch_size}) must be divisible by the number of devices ({devices})")
        trainer = make_train(config, trainer.given_env, batch_sharding=sharding.batch_sharding(mesh))
    state = jax.eval_shape(trainer.init, key, hp)
    shardings = sharding.state_shardings(state, mesh, config.env.num_envs, config.buffer_capacity, buffer=placement.buffer)
    whole = sharding.replicated(mesh)
    compiled, seconds = compile_concurrently({
        "chunk": (jax.jit(trainer.chunk, in_shardings=(shardings, whole), out_shardings=(shardings, whole),
                          donate_argnums=(0,)), (state, hp)),
        "evaluate": (jax.jit(_evaluation(trainer)), (state.learner.actor_params, key, hp)),
        "init": (jax.jit(trainer.init, in_shardings=(whole, whole), out_shardings=shardings), (key, hp)),
    })
    return Programs(trainer, placement, **compiled, compile_s=seconds, state_shardings=shardings)


def _members(trainer, placement: SweepMembers, keys, hp) -> Programs:
    init, chunk, evaluate = jax.vmap(trainer.init), jax.vmap(trainer.chunk), jax.vmap(_evaluation(trainer))
    state = jax.eval_shape(init, keys, hp)
    if placement.mesh is None:
        jitted = {"chunk": jax.jit(chunk, donate_argnums=(0,)), "evaluate": jax.jit(evaluate), "init": jax.jit(init)}
        shardings = None
    else:
        mesh = placement.mesh
        shardings = sharding.member_shardings(state, mesh)
        hp_sh, key_sh = sharding.member_shardings(hp, mesh), sharding.member_shardings(keys, mesh)
        metrics_sh = sharding.batch_sharding(mesh)
        jitted = {
            "chunk": jax.jit(chunk, in_shardings=(shardings, hp_sh), out_shardings=(shardings, metrics_sh), donate_argnums=(0,)),
            "evaluate": jax.jit(evaluate, in_shardings=(shardings.learner.actor_params, key_sh, hp_sh)),
            "init": jax.jit(init, in_shardings=(key_sh, hp_sh), out_shardings=shardings),
        }
    compiled, seconds = compile_concurrently({
        "chunk": (jitted["chunk"], (state, hp)),
        "evaluate": (jitted["evaluate"], (state.learner.actor_params, keys, hp)),
        "init": (jitted["init"], (keys, hp)),
    })
    return Programs(trainer, placement, **compiled, compile_s=seconds, state_shardings=shardings)


def _evaluation(trainer: Trainer) -> Callable:
    """``evaluate(actor_params, key, hp)``: the trainer's evaluation on its default episodes."""
    return lambda params, key, hp: trainer.evaluate(params, key, hp)


def in_background(eval_compile: str) -> bool:
    """Whether ``ProgramConfig.eval_compile`` compiles the evaluation in the background here."""
    return eval_compile == "background" or (eval_compile == "auto" and jax.default_backend() != "cpu")


def compile_concurrently(programs: dict[str, tuple[Any, tuple]], background: tuple[str, ...] = ()
                         ) -> tuple[dict[str, Any], float]:
    """AOT-compiles ``{name: (jitted function, example args)}``; returns ({name: compiled}, seconds).

    Tracing and lowering (Python, holding the GIL) run in turn, in the order given; each
    program's XLA compilation starts in a thread as soon as it is lowered. The programs named in
    ``background`` are traced, lowered and compiled in a thread of their own once the others are
    lowered, and come back as ``BackgroundProgram``s, whose first call waits for them; the
    seconds are those until the others are compiled.
    """
    start = time.perf_counter()
    pool = ThreadPoolExecutor(len(programs), thread_name_prefix="snntd3-compile")
    futures = {name: pool.submit(jitted.lower(*args).compile)
               for name, (jitted, args) in programs.items() if name not in background}
    later = {name: pool.submit(_compile_timed, *programs[name]) for name in background}
    try:
        compiled = {name: future.result() for name, future in futures.items()}
    finally:
        pool.shutdown(wait=False)  # the background compiles go on
    seconds = time.perf_counter() - start
    compiled.update({name: BackgroundProgram(future) for name, future in later.items()})
    return {name: compiled[name] for name in programs}, seconds


def _compile_timed(jitted, args: tuple) -> tuple[Any, float]:
    start = time.perf_counter()
    return jitted.lower(*args).compile(), time.perf_counter() - start


class BackgroundProgram:
    """A program compiled in a background thread (``compile_concurrently``): called like the
    compiled program, its first call waits for the compile; ``compile_s`` is how long that took
    (None until then), ``on_ready(program)`` runs once with it (the executable cache's store)."""

    def __init__(self, future: Future):
        self.future = future
        self.program = None
        self.compile_s: float | None = None
        self.on_ready: Callable[[Any], None] | None = None

    @property
    def ready(self) -> bool:
        return self.program is not None or self.future.done()

    def __call__(self, *args):
        if self.program is None:
            self.program, self.compile_s = self.future.result()
            if self.on_ready is not None:
                self.on_ready(self.program)
        return self.program(*args)


__all__ = ["BackgroundProgram", "DeviceMesh", "OneDevice", "Placement", "Programs", "SweepMembers", "compile_concurrently", "compile_programs",
           "forget_compiled", "host_loop_for", "program_names"]
