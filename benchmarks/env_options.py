"""Option sets for the env benchmarks: solver iterations and MuJoCo disable flags, by name.

An option set is a comma list of ``key=value`` (keys left out keep the model's own setting):

    iter=N        solver iterations (1 removes MJX's solver while_loop, whose condition the
                  host reads back at every trip on a GPU)
    ls=N          line-search iterations
    solver=S      constraint solver: newton (the arm's), cg (MJX's conjugate gradient: no
                  Cholesky factorisation, so no cuSOLVER call per step) or pgs (classic only:
                  MJX 3.17 has no PGS)
    off=A+B       MuJoCo disable flags to set: sensor, warmstart, contact, limit, eulerdamp
                  (contact and limit change the task: for a cost breakdown only)
    on=A+B        the same flags to clear
    unroll=N      unroll the scan over steps N times (MJX timing only)
    reset=whole   the automatic reset as a select over all of mjx.Data (MJX timing only)
    physics=only  mjx.step alone on the batch, no observation, reward, metrics or reset (MJX only)
    linalg=L      MJX's dense Cholesky factor and solve: unrolled (written out for the arm's 3x3
                  matrices, envs/small_linalg.py; the env's default) or library (jax.scipy.linalg:
                  cuSOLVER/cuBLAS calls outside XLA's fusions on a GPU); MJX only
"""

from __future__ import annotations

import mujoco

import envs

FLAGS = {
    "sensor": mujoco.mjtDisableBit.mjDSBL_SENSOR,
    "warmstart": mujoco.mjtDisableBit.mjDSBL_WARMSTART,
    "contact": mujoco.mjtDisableBit.mjDSBL_CONTACT,
    "limit": mujoco.mjtDisableBit.mjDSBL_LIMIT,
    "eulerdamp": mujoco.mjtDisableBit.mjDSBL_EULERDAMP,
}
SOLVERS = {
    "newton": mujoco.mjtSolver.mjSOL_NEWTON,
    "cg": mujoco.mjtSolver.mjSOL_CG,
    "pgs": mujoco.mjtSolver.mjSOL_PGS,
}
KEYS = ("iter", "ls", "solver", "off", "on", "unroll", "reset", "physics", "linalg")
LINALGS = ("library", "unrolled")


def parse_options(spec: str) -> dict:
    """``"iter=1,off=sensor+warmstart"`` -> ``{"iter": "1", "off": "sensor+warmstart"}``, checked."""
    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key not in KEYS:
            raise SystemExit(f"bad option {item!r}: expected key=value with key in {', '.join(KEYS)}")
        out[key] = value
    if "solver" in out and out["solver"] not in SOLVERS:
        raise SystemExit(f"unknown solver {out['solver']!r}: choose from {', '.join(SOLVERS)}")
    if "linalg" in out and out["linalg"] not in LINALGS:
        raise SystemExit(f"unknown linalg {out['linalg']!r}: choose from {', '.join(LINALGS)}")
    for key in ("off", "on"):
        for flag in filter(None, out.get(key, "").split("+")):
            if flag not in FLAGS:
                raise SystemExit(f"unknown disable flag {flag!r}: choose from {', '.join(FLAGS)}")
    return out


def apply_options(model: mujoco.MjModel, opts: dict) -> mujoco.MjModel:
    """Sets the solver iterations and disable flags of ``opts`` on ``model`` (in place)."""
    model.opt.iterations = int(opts.get("iter", model.opt.iterations))
    model.opt.ls_iterations = int(opts.get("ls", model.opt.ls_iterations))
    if "solver" in opts:
        model.opt.solver = int(SOLVERS[opts["solver"]])
    for flag in filter(None, opts.get("off", "").split("+")):
        model.opt.disableflags |= int(FLAGS[flag])
    for flag in filter(None, opts.get("on", "").split("+")):
        model.opt.disableflags &= ~int(FLAGS[flag])
    return model


def make_env(opts: dict) -> envs.Reacher3D:
    """A Reacher3D (touch sensor off, as it ships; ``on=sensor`` turns it on) with ``opts`` applied.

    With physics=only its step is mjx.step alone; linalg=library builds it with
    ``unrolled_linalg=False``; reset=whole selects all of mjx.Data at an automatic reset.
    """
    env = envs.Reacher3D(unrolled_linalg=opts.get("linalg", "unrolled") == "unrolled",
                         reset_fields="all" if opts.get("reset") == "whole" else "inputs")
    apply_options(env.mj_model, opts)
    env.refresh_model()
    if opts.get("physics") == "only":
        def physics_step(state, action):
            return state.replace(data=env.physics_step(state.data.replace(ctrl=action)), reward=state.data.qpos[0])
        env.step = physics_step
    return env


def describe(model: mujoco.MjModel) -> str:
    """``iterations=2 ls_iterations=4 disabled=warmstart+sensor`` for a model (``solver=cg ...`` if not Newton)."""
    off = [name for name, bit in FLAGS.items() if model.opt.disableflags & int(bit)]
    solver = next(name for name, value in SOLVERS.items() if int(value) == int(model.opt.solver))
    prefix = "" if solver == "newton" else f"solver={solver} "
    return f"{prefix}iterations={model.opt.iterations} ls_iterations={model.opt.ls_iterations} disabled={'+'.join(off) or 'none'}"
