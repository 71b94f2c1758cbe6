#!/usr/bin/env python3
"""Where the env step's time goes at few envs: solver iterations and scan unrolling.

Each variant is the full ``Reacher3D.step`` vmapped inside ``lax.scan`` (as
benchmarks/env_throughput.py times it) with the solver's ``iterations`` / ``ls_iterations``
changed and the scan over steps unrolled ``unroll`` times. One ``iterations`` removes MJX's
solver ``while_loop`` (its condition is read back by the host at every trip on a GPU). The
accuracy of each option set against MuJoCo's defaults is benchmarks/env_throughput.py's
accuracy line (``--accuracy``, classic MuJoCo on the CPU).

    python benchmarks/env_variants.py --envs 256 65536 --variant 2,4,1 --variant 1,4,1 --variant 2,4,8
"""

from __future__ import annotations

import argparse
import json

import jax

from env_throughput import env_with_solver, time_mjx


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 65536])
    parser.add_argument("--variant", action="append", default=None, metavar="ITER,LS_ITER,UNROLL")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    jax.config.update("jax_default_matmul_precision", "highest")
    rows = []
    for spec in args.variant or ["2,4,1", "1,4,1", "2,4,8"]:
        iterations, ls_iterations, unroll = (int(x) for x in spec.split(","))
        env = env_with_solver(iterations, ls_iterations)
        for n in args.envs:
            r = time_mjx(env, n, args.steps, args.repeats, unroll=unroll)
            r.update(iterations=iterations, ls_iterations=ls_iterations, unroll=unroll)
            rows.append(r)
            print(r, flush=True)
    print(f"\n{jax.devices()[0].device_kind}")
    print("| iterations | ls_iterations | unroll | envs | steps/s | compile s |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['iterations']} | {r['ls_iterations']} | {r['unroll']} | {r['num_envs']:,} | "
              f"{r['steps_per_s'] / 1e6:.2f}M | {r['compile_s']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"device": jax.devices()[0].device_kind, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
