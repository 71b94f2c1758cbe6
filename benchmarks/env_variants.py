#!/usr/bin/env python3
"""Where the env step's time goes: solver options, disabled model parts, scan unrolling, the reset.

Each variant is the full ``Reacher3D.step`` vmapped inside ``lax.scan`` (as
benchmarks/env_throughput.py times it) with an option set of benchmarks/env_options.py
(solver iterations, disable flags, scan unrolling, the reset, physics alone), e.g.

    python benchmarks/env_variants.py --envs 256 65536 --variant "" --variant iter=1 --variant off=sensor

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
    variants = [(spec, parse_options(spec)) for spec in (args.variant or ["", "iter=1", "off=sensor"])]
    jax.config.update("jax_default_matmul_precision", "highest")
    rows = []
    inputs_only = reacher3d._select
    whole = lambda finished, fresh, stepped: jax.tree.map(lambda a, b: jnp.where(finished, a, b), fresh, stepped)  # noqa: E731
    for spec, v in variants:
        reacher3d._select = whole if v.get("reset") == "whole" else inputs_only
        env = make_env(v)
        for n in args.envs:
            r = time_mjx(env, n, args.steps, args.repeats, unroll=int(v.get("unroll", 1)))
            r.update(variant=spec or "env as shipped", iterations=int(env.mj_model.opt.iterations),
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
