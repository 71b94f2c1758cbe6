#!/usr/bin/env python3
"""Firing rates, synaptic operations and the energy proxy per action of a trained SAN.

    python benchmarks/energy_table.py                                   # checkpoints/reacher3d_snn
    python benchmarks/energy_table.py --checkpoint runs/snn_seed0 --json energy.json

Observations come from the random-target evaluation on MJX: ``--envs`` episodes (fresh
random start and target each, from ``--seed``, the evaluation seed of evaluate.py) run under
the deterministic policy for ``--steps`` steps; each episode contributes the observation at
one step drawn uniformly from those steps, so the 1,000 observations (by default) cover the
reaching motion and not only the start at rest. The proxy (snntd3_jax/policy/energy.py) prices
accumulates at 0.9 pJ and multiply-accumulates at 4.6 pJ (Horowitz, ISSCC 2014, 45 nm); the
MLP column is the dense MAC count of the MLP actor of the same size, which needs no weights.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from benchmarks._tables import markdown_table

DEFAULT_CHECKPOINT = Path("checkpoints/reacher3d_snn")


def collect_observations(policy, envs: int, steps: int, seed: int):
    """(envs, 18) float32 observations of the random-target evaluation (see visited_observations)."""
    from envs import Reacher3D
    from snntd3_jax.policy.evaluation import visited_observations

    env = Reacher3D(episode_length=max(policy.config.env.episode_length, steps))
    return visited_observations(env, policy.apply, envs, steps, seed)


def render_markdown(report: dict) -> str:
    """SAN against the same-size MLP, one row per figure (the JSON of main)."""
    t, h = report["timesteps"], report["hidden"]
    rows = [
        ("mean firing rate, layer 1 / layer 2 (spikes per neuron per step)",
         f"{report['firing_rate_layer1']:.3f} / {report['firing_rate_layer2']:.3f}", None),
        ("spikes per action, layer 1 / layer 2",
         f"{report['spikes_per_action_layer1']:.1f} / {report['spikes_per_action_layer2']:.1f}", None),
    ]
    for layer in (1, 2):
        if f"spikes_per_timestep_layer{layer}" in report:
            rows.append((f"spikes per timestep, layer {layer}",
                         " ".join(f"{v:.1f}" for v in report[f"spikes_per_timestep_layer{layer}"]), None))
    rows += [
        ("nonzero encoded inputs (of 36)", f"{report['nonzero_inputs_per_action']:.1f}", "36 (dense)"),
        (f"MACs (SAN: T = {t} x nonzero inputs x {h}, the real-valued first layer)", f"{report['macs_per_action']:,.0f}",
         f"{report['mlp_equivalent_macs']:,.0f}"),
        ("accumulates (spikes x fan-out)", f"{report['acs_per_action']:,.0f}", "0"),
        (f"energy at {report.get('mac_pj', 4.6)} pJ/MAC and {report.get('ac_pj', 0.9)} pJ/AC",
         f"{report['energy_pj_per_action'] / 1e3:.1f} nJ", f"{report['mlp_equivalent_energy_pj'] / 1e3:.1f} nJ"),
        ("SAN / MLP", f"{report['energy_ratio_snn_to_mlp']:.2f}", "1"),
    ]
    return markdown_table(["per action", "SAN", "MLP (same size)"], rows, "lrr", drop_empty=False)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("--checkpoint", type=Path, default=None, help=f"policy, run or step directory (default: {DEFAULT_CHECKPOINT})")
    p.add_argument("--envs", type=int, default=1000, help="random-target episodes, one observation each (default: 1000)")
    p.add_argument("--steps", type=int, default=100, help="steps of each episode to draw the observation from (default: 100)")
    p.add_argument("--seed", type=int, default=12345, help="seed of the targets and of the drawn steps (default: 12345)")
    p.add_argument("--json", type=Path, default=None, help="also write the report to this JSON file")
    args = p.parse_args(argv)
    checkpoint = args.checkpoint or DEFAULT_CHECKPOINT
    if not checkpoint.exists():
        print(f"energy_table.py: error: checkpoint not found: {checkpoint} (pass --checkpoint)", file=sys.stderr)
        return 2
    if args.envs < 1 or args.steps < 1:
        print("energy_table.py: error: --envs and --steps must be >= 1", file=sys.stderr)
        return 2
    from snntd3_jax.training import runtime
    from snntd3_jax.files import CheckpointError
    from snntd3_jax.policy.energy import AC_PJ, MAC_PJ, energy_report
    from snntd3_jax.policy.loader import load_policy

    runtime.configure("highest", compilation_cache=True)
    try:
        policy = load_policy(checkpoint)
    except CheckpointError as err:
        print(f"energy_table.py: error: {err}", file=sys.stderr)
        return 2
    if policy.config.network.actor != "snn":
        actor = policy.config.network.actor
        print(f"energy_table.py: error: {checkpoint} holds the {actor!r} actor; the proxy compares a SAN", file=sys.stderr)
        return 2
    import jax

    start = time.perf_counter()
    observations = collect_observations(policy, args.envs, args.steps, args.seed)
    report = energy_report(policy, observations)
    c = policy.config
    print(f"checkpoint {checkpoint}: SAN 36 -> IF({c.network.hidden}) -> IF({c.network.hidden}) -> 3, T={c.network.timesteps}, "
          f"threshold {c.hyper.threshold}, leak {c.hyper.leak}, reset {c.network.reset}")
    print(f"{report['observations']} observations: MJX random-target episodes (seed {args.seed}), one per episode "
          f"at a uniform random step of the first {args.steps}, deterministic policy; "
          f"{time.perf_counter() - start:.1f} s on {jax.devices()[0].device_kind}")
    print(f"prices: AC {AC_PJ} pJ, MAC {MAC_PJ} pJ (Horowitz, ISSCC 2014, 45 nm)\n")
    print(render_markdown(report))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        record = {"checkpoint": str(checkpoint), "envs": args.envs, "steps": args.steps, "seed": args.seed, **report}
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
