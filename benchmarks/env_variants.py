#!/usr/bin/env python3
"""Where the env step's time goes: solver iterations, scan unrolling, the automatic reset.

Each variant is the full ``Reacher3D.step`` vmapped inside ``lax.scan`` (as
benchmarks/env_throughput.py times it) with the solver's ``iterations`` / ``ls_iterations``
changed and the scan over steps unrolled ``unroll`` times. One ``iterations`` removes MJX's
solver ``while_loop`` (its condition is read back by the host at every trip on a GPU). The
accuracy of each option set against MuJoCo's defaults is benchmarks/env_throughput.py's
accuracy line (classic MuJoCo on the CPU). A fourth field ``whole`` times the automatic
reset as a select over all of mjx.Data (what ``envs/reacher3d.py`` did before it selected
only the input fields), to measure what that costs.

    python benchmarks/env_variants.py --envs 256 65536 --variant 2,4,1 --variant 2,4,1,whole --variant 1,4,1
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp

from envs import reacher3d
from env_throughput import env_with_solver, time_mjx


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 65536])
    parser.add_argument("--variant", action="append", default=None, metavar="ITER,LS_ITER,UNROLL[,whole]")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jax.config.update("jax_default_matmul_precision", "highest")
    rows = []
    inputs_only = reacher3d._select
    whole = lambda finished, fresh, stepped: jax.tree.map(lambda a, b: jnp.where(finished, a, b), fresh, stepped)  # noqa: E731
    for spec in args.variant or ["2,4,1", "2,4,1,whole", "1,4,1", "2,4,8"]:
        fields = spec.split(",")
        iterations, ls_iterations, unroll = (int(x) for x in fields[:3])
        reset = fields[3] if len(fields) > 3 else "inputs"
        reacher3d._select = whole if reset == "whole" else inputs_only
        env = env_with_solver(iterations, ls_iterations)
        for n in args.envs:
            r = time_mjx(env, n, args.steps, args.repeats, unroll=unroll)
            r.update(iterations=iterations, ls_iterations=ls_iterations, unroll=unroll, reset=reset)
            rows.append(r)
            print(r, flush=True)
    print(f"\n{jax.devices()[0].device_kind}")
    print("| iterations | ls_iterations | unroll | reset selects | envs | steps/s | compile s |")
    print("| ---: | ---: | ---: | --- | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['iterations']} | {r['ls_iterations']} | {r['unroll']} | {r['reset']} | {r['num_envs']:,} | "
              f"{r['steps_per_s'] / 1e6:.2f}M | {r['compile_s']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": jax.devices()[0].device_kind, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
