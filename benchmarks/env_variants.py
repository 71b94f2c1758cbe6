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
solver (``python -c "from benchmarks import env_throughput as e, env_options as o; import envs;
m = o.apply_options(envs.load_model(), o.parse_options('solver=cg')); print(e.accuracy_gap(tuned=m))"``, CPU).
MJX's Warp implementation (``mjx.put_model(..., impl='warp')``) needs the ``warp-lang`` and
``mujoco-warp`` packages (mujoco-warp 3.17.0 matches mujoco 3.17); it is not a dependency.

The accuracy of a solver option set against MuJoCo's defaults is benchmarks/env_throughput.py's
accuracy line (classic MuJoCo on the CPU).
"""

from __future__ import annotations

import argparse

import jax
from benchmarks._tables import markdown_table, ratio, show_and_save
from benchmarks.env_options import make_env, parse_options
from benchmarks.env_throughput import time_mjx


def describe_variant(spec: str, iterations: int) -> str:
    """An option set in words, as the arm differs from it: ``1 iteration, no warm start, touch sensor``."""
    opts = parse_options(spec)
    if opts.get("physics") == "only":
        library = ", library Cholesky" if opts.get("linalg") == "library" else ""
        return f"the same, `mjx.step` alone (no observation, reward, metrics or reset){library}"
    on, off = opts.get("on", "").split("+"), opts.get("off", "").split("+")
    words = [f"{iterations} iteration{'s' if iterations != 1 else ''}",
             "warm start" if "warmstart" in on else "no warm start",
             "touch sensor" if "sensor" in on else "no touch sensor"]
    words += [f"{flag} off" for flag in off if flag and flag not in ("warmstart", "sensor")]
    words += [f"{k}={v}" for k, v in opts.items() if k not in ("iter", "on", "off")]
    return ", ".join(words) + (" (as shipped)" if not spec else "")


def render_markdown(data: dict) -> str:
    """One row per variant, one column per number of envs; the shipped env also against the first variant."""
    counts = sorted({r["num_envs"] for r in data["rows"]})
    variants = list(dict.fromkeys(r["variant"] for r in data["rows"]))
    cell = {(r["variant"], r["num_envs"]): r for r in data["rows"]}
    first = variants[0]
    rows = []
    for v in variants:
        spec = "" if v == "env as shipped" else v
        iterations = next(r["iterations"] for r in data["rows"] if r["variant"] == v)
        row = [describe_variant(spec, iterations), f"`{spec}`" if spec else '`""`']
        for n in counts:
            r = cell.get((v, n))
            text = None if r is None else f"{r['steps_per_s'] / 1e6:#.3g}M"
            base = cell.get((first, n))
            if r is not None and v == "env as shipped" and v != first and base:
                text += f" ({ratio(r['steps_per_s'] / base['steps_per_s'], '.2f')})"
            row.append(text)
        rows.append(row)
    return markdown_table(["options", "`--variant`", *(f"{n:,} envs" for n in counts)], rows, "ll" + "r" * len(counts))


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
    for spec, v in variants:
        env = make_env(v)
        for n in args.envs:
            r = time_mjx(env, n, args.steps, args.repeats, unroll=int(v.get("unroll", 1)))
            r.update(variant=spec or "env as shipped", solver=int(env.mj_model.opt.solver), iterations=int(env.mj_model.opt.iterations),
                     ls_iterations=int(env.mj_model.opt.ls_iterations))
            rows.append(r)
            print(r, flush=True)
    results = {"device": jax.devices()[0].device_kind, "rows": rows}
    print(f"\n{results['device']}")
    show_and_save(results, render_markdown, args.json)


if __name__ == "__main__":
    main()
