#!/usr/bin/env python3
"""Where the env step's time goes: solver options, disabled model parts, scan unrolling, the reset.

Each variant is the full ``Reacher3D.step`` vmapped inside ``lax.scan`` (as
benchmarks/env_throughput.py times it) with an option set of benchmarks/env_options.py
(solver iterations, disable flags, scan unrolling, the reset, physics alone), e.g.

    python benchmarks/env_variants.py --envs 256 65536 --variant "" --variant iter=1 --variant off=sensor
    python benchmarks/env_variants.py --envs 256 4096 --variant "" --variant solver=cg --variant solver=cg,iter=3

``solver=cg`` is MJX's conjugate-gradient solver in place of Newton's method: it needs no
Cholesky factorisation of the constraint Hessian (a cuSOLVER call outside XLA's fusions on
a GPU). Its accuracy on classic MuJoCo (the accuracy line, ``--options solver=cg``), 20
episodes of 500 random-torque steps against MuJoCo's default options: 0.056 mm mean and
4.5 mm worst fingertip gap with one iteration, against 0.163 / 9.1 mm for the arm's Newton
solver (``python -c "import env_throughput as e, env_options as o, envs; m = o.apply_options(envs.load_model(),
o.parse_options('solver=cg')); print(e.accuracy_gap(tuned=m))"`` in benchmarks/, CPU).
MJX's Warp implementation (``mjx.put_model(..., impl='warp')``) needs the ``warp-lang`` and
``mujoco-warp`` packages (mujoco-warp 3.17.0 matches mujoco 3.17); it is not a dependency.

The accuracy of a solver option set against MuJoCo's defaults is benchmarks/env_throughput.py's
accuracy line (classic MuJoCo on the CPU).
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
from envs import reacher3d
from env_options import make_env, parse_options
from env_throughput import time_mjx


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 65536])
    parser.add_argument("--variant", action="append", default=None, metavar="KEY=VALUE,...")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    variants = [(spec, parse_options(spec)) for spec in (args.variant or ["", "solver=cg", "off=sensor"])]
    jax.config.update("jax_default_matmul_precision", "highest")
    rows = []
    inputs_only = reacher3d._select
    whole = lambda finished, fresh, stepped: jax.tree.map(lambda a, b: jnp.where(finished, a, b), fresh, stepped)  # noqa: E731
    for spec, v in variants:
        reacher3d._select = whole if v.get("reset") == "whole" else inputs_only
        env = make_env(v)
        for n in args.envs:
            r = time_mjx(env, n, args.steps, args.repeats, unroll=int(v.get("unroll", 1)))
            r.update(variant=spec or "env as shipped", solver=int(env.mj_model.opt.solver), iterations=int(env.mj_model.opt.iterations),
                     ls_iterations=int(env.mj_model.opt.ls_iterations))
            rows.append(r)
            print(r, flush=True)
    reacher3d._select = inputs_only
    print(f"\n{jax.devices()[0].device_kind}")
    print("| variant | envs | steps/s | compile s |")
    print("| --- | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['variant']} | {r['num_envs']:,} | {r['steps_per_s'] / 1e6:.3f}M | {r['compile_s']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": jax.devices()[0].device_kind, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
