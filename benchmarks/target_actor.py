#!/usr/bin/env python3
"""The online actor against TD3's target actor, checkpoint by checkpoint, on the same fresh targets.

    python benchmarks/target_actor.py --run runs/snn --json target_actor.json
    python benchmarks/target_actor.py --run runs/snn --episodes 1000 --seed 790001 --steps 40 80

TD3 keeps a target actor, a Polyak average of the actor (``tau`` per actor update), for its
critics' targets. Averaged weights are often steadier than the last ones, so the target actor
may hold more often at the same point of training, and a run that stops at a confirmed
success rate could stop sooner by evaluating it. This script asks whether it does: for each
checkpoint of a run directory (each holds the whole training state, target actor included) it
evaluates both actors on MJX with one key, so on the same targets and start poses, and prints
reached, held and the median final distance side by side. Nothing is trained or written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks._tables import fixed, markdown_table, show_and_save

EVAL_SEED = 790001  # fresh targets: the seed of the recipe page's checks, which no run trains on


def compare(run_dir: Path, episodes: int, seed: int, steps: list[int] | None = None) -> dict:
    """{"rows": one per checkpoint step and actor, ...}: both actors of each checkpoint on the same targets."""
    import jax

    from snntd3_jax.checkpoints import RunCheckpoints, read_config
    from snntd3_jax.config import EVAL_ACTORS
    from snntd3_jax.training.trainer import make_train

    config = read_config(run_dir / "config.json")
    trainer, hp = make_train(config), config.hyperparams()
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0), hp)
    evaluate = jax.jit(lambda params, key: trainer.evaluate(params, key, hp, episodes))
    key = jax.random.PRNGKey(seed)
    checkpoints = RunCheckpoints(run_dir, read_only=True)
    rows = []
    try:
        available = checkpoints.steps()
        missing = sorted(set(steps or []) - set(available))
        if missing:
            raise SystemExit(f"target_actor.py: error: {run_dir} has no checkpoint step {missing} (it has {available})")
        for step in steps or available:
            state, meta = checkpoints.restore(template, step)
            for actor in EVAL_ACTORS:
                summary = evaluate(state.learner.actor(actor), key).summary()
                rows.append({"step": step, "chunk": meta.get("chunk"), "env_steps": int(state.env_steps), "actor": actor,
                             "reached": summary["reached_rate"], "held": summary["held_rate"],
                             "final_distance_mm_median": summary["final_distance_mm_median"]})
                print(f"  step {step} {actor:>6}: reached {summary['reached_rate']:.3f} held {summary['held_rate']:.3f}",
                      file=sys.stderr, flush=True)
    finally:
        checkpoints.close()
    return {"run": str(run_dir), "episodes": episodes, "seed": seed, "tau": float(hp.tau),
            "rows": rows}


def render_markdown(report: dict) -> str:
    by_step: dict[int, dict[str, dict]] = {}
    for row in report["rows"]:
        by_step.setdefault(row["step"], {})[row["actor"]] = row
    table = []
    for step, pair in by_step.items():
        online, target = pair.get("online"), pair.get("target")
        first = online or target
        cells = [step, f"{first['env_steps'] / 1e6:.2f}M"]
        for row in (online, target):
            cells.append(None if row is None else f"{row['reached']:.3f} / {row['held']:.3f} / "
                         f"{fixed(row['final_distance_mm_median'], '.2f', ' mm')}")
        table.append(cells)
    head = markdown_table(["checkpoint", "env steps", "online actor: reached / held / median final distance",
                           "target actor"], table, "rrll")
    return head + f"\n{report['episodes']} episodes per actor and checkpoint, key {report['seed']}, the same for both actors.\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", required=True, type=Path, help="a run directory with checkpoints/")
    parser.add_argument("--episodes", type=int, default=1000, help="fresh targets per actor and checkpoint")
    parser.add_argument("--seed", type=int, default=EVAL_SEED, help=f"the evaluation key (default {EVAL_SEED})")
    parser.add_argument("--steps", type=int, nargs="+", default=None, help="checkpoint steps (default: all)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if not (args.run / "checkpoints").is_dir() or not (args.run / "config.json").is_file():
        parser.error(f"{args.run} is not a run directory with checkpoints/ and config.json")
    show_and_save(compare(args.run, args.episodes, args.seed, args.steps), render_markdown, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
