#!/usr/bin/env python3
"""Runs the benchmark stages of benchmarks/stages.py and renders their tables.

Each stage runs one script of this folder (or train.py / evaluate.py) in a subprocess and
leaves one JSON file in ``--out``, stamped with its meta (date, card, CPU, versions, the
commands that ran). The tables are rendered from those files into ``--out/results.md``;
``--update-results`` also copies the new files into benchmarks/results/ and re-renders the
marked blocks of the pages under benchmarks/pages/ (``<!-- rendered: NAME -->`` ...
``<!-- /rendered -->``, NAME a file of benchmarks/results/) and the summary of
benchmarks/RESULTS.md, leaving their prose alone. Stages:

{stages}

On a CUDA host, after the README's install (plus the extras a stage names):

    python benchmarks/run_all.py --out runs/bench                       # every stage (about an hour)
    python benchmarks/run_all.py --out runs/bench --stages env throughput
    python benchmarks/run_all.py --out runs/bench --stages success --seeds 1 2 3 --update-results
    python benchmarks/run_all.py --out runs/bench --render-only         # re-render runs/bench/results.md
    python benchmarks/run_all.py --render-only --update-results         # re-render the pages from benchmarks/results/
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from benchmarks import report, runner
from benchmarks.runner import UsageError, load_json
from benchmarks.stages import CHECKPOINT, STAGES, output_name


# -- the command line ------------------------------------------------------------------------
def _stage_options(parser: argparse.ArgumentParser) -> None:
    """The options that single stages read."""
    add = parser.add_argument
    add("--baseline-budget-s", type=float, default=1800, help="baseline stage: SB3's training wall-clock, s (30 minutes)")
    add("--env-envs", type=int, nargs="+", default=[256, 4096, 65536])
    add("--throughput-envs", type=int, nargs="+", default=[256, 1024, 4096])
    add("--iters-per-chunk", type=int, default=50, help="throughput stage: iterations per timed chunk")
    add("--scan-members", type=int, nargs="+", default=[1, 16, 64])
    add("--scan-candidate", default=None, metavar="NAME",
        help="scan stage: the members' config from this benchmarks/recipe_probe.py candidate "
             "(its envs and precision; results in scan_NAME.json)")
    add("--scan-precision", default="highest", choices=["highest", "high", "default"],
        help="scan stage: the networks' matmul precision (train.py --network-precision)")
    add("--compile-levers", nargs="+", default=["default"], metavar="LEVER",
        help="compile stage: levers of benchmarks/compile_time.py (the first is the run-time reference)")
    add("--compile-concurrent", action="store_true",
        help="compile stage: compile the levers at the same time, one process each (compile_concurrent.json)")
    add("--compile-name", default=None, metavar="NAME",
        help="compile stage: the results file NAME.json (default compile, or compile_concurrent), "
             "so that another set of levers keeps a table of its own")
    add("--recipe-candidates", nargs="+", default=["default", "n3_1024_noise"],
        help="recipe stage: candidates of benchmarks/recipe_probe.py")
    add("--recipe-budget-s", type=float, default=60, help="recipe stage: seconds of training per run")
    add("--recipe-cache", choices=["cold", "warm"], default="cold",
        help="recipe stage: an empty compilation cache per run, or one cache for all (each candidate's "
             "first run fills it, the later ones start warm)")
    add("--recipe-extra", default="", metavar="OPTIONS",
        help="recipe stage: train.py options added to every run, e.g. --recipe-extra=--executable-cache")
    add("--recipe-name", default=None, metavar="NAME",
        help="recipe stage: the results file NAME.json (default recipe), so that another comparison "
             "keeps a table of its own")
    add("--posture-name", default=None, metavar="NAME",
        help="posture and following stages: the results files NAME.json and NAME_following.json (default "
             "posture and following), so that another set of candidates keeps tables of its own")
    add("--peers-contenders", nargs="+", default=["snn", "mlp", "brax_ppo", "brax_sac"])
    add("--peers-name", default=None, metavar="NAME",
        help="peers stage: the results files NAME.json and NAME.png (default peers), so that a race of "
             "other contenders keeps a table of its own")
    add("--peers-budget-s", type=float, default=600, help="peers stage: wall-clock per contender, compile included")
    add("--peers-ours-options", default="", metavar='"OPTIONS"',
        help="peers stage: train.py options for our contenders instead of the defaults")
    add("--peers-matmul-precision", default="highest", choices=("highest", "high", "default"),
        help="peers stage: the Brax contenders' jax_default_matmul_precision (ours follow their config)")
    add("--peers-triton-gemm", default="true", choices=("true", "false"),
        help="peers stage: XLA's Triton GEMMs for the Brax contenders")
    add("--peers-eval-interval-s", type=float, default=15.0,
        help="peers stage: the wall-clock grid on which every contender is scored (a finer grid resolves shorter races)")
    add("--peers-sweep", action="store_true", help="peers stage: sweep the Brax contenders first")
    add("--sim2sim-checkpoint", default=CHECKPOINT, help=f"sim2sim stage: the policy ({CHECKPOINT})")
    add("--candidates", nargs="+", default=[], metavar="LABEL=PATH",
        help="posture and following stages: policies to score beside the release, in the same call")
    add("--following-seed", type=int, default=None, metavar="N",
        help="following stage: the seed of its episodes (following.py's default otherwise), so that a "
             "candidate picked on one set of episodes is scored on others")
    add("--following-episodes", type=int, default=None, metavar="N",
        help="following stage: episodes per motion and policy (following.py's default otherwise)")
    add("--brax-ppo", nargs="+", default=[], metavar="LABEL=FILE",
        help="posture stage: Brax PPO policies that the peers stage wrote (peers/brax_ppo.policy.npz)")
    add("--broad-dir", default=None,
        help="broad stage: a folder of BROAD .hdf5 trials (Laidig et al. 2021; the stage is skipped without it)")


def build_parser() -> argparse.ArgumentParser:
    listing = "\n".join(f"    {name + ' ':<14}{stage.about}" for name, stage in STAGES.items())
    parser = argparse.ArgumentParser(description=__doc__.format(stages=listing),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add = parser.add_argument
    add("--out", type=Path, default=None, help="folder for the JSON files, logs and runs")
    add("--stages", nargs="+", default=[n for n, s in STAGES.items() if not s.opt_in], metavar="STAGE",
        help=f"any of: {', '.join(STAGES)} (default: all but {', '.join(n for n, s in STAGES.items() if s.opt_in)})")
    add("--render-only", action="store_true", help="run nothing; render what --out holds")
    add("--update-results", action="store_true",
        help="copy the new files into benchmarks/results/ and re-render benchmarks/pages/ and benchmarks/RESULTS.md")
    add("--num-envs", type=int, default=1024,
        help="success stage: train.py's --num-envs (default 1,024, the defaults'; other counts scale the recipe)")
    add("--seeds", type=int, nargs="+", default=[1, 2, 3], help="fresh seeds (0 was the tuning seed)")
    add("--budget-s", type=float, default=600, help="training seconds per run of the success stage")
    add("--train-args", nargs=argparse.REMAINDER, default=[], help="extra train.py options (last)")
    add("--eval-episodes", type=int, default=1000)
    _stage_options(parser)
    add("--stage-timeout-s", type=float, default=None, help="kill any one command after this long")
    return parser


# -- running ---------------------------------------------------------------------------------
def run_stages(args, argv: list[str], out: Path) -> list[str]:
    """Runs ``args.stages`` into ``out`` and stamps every file they wrote; returns those files' names."""
    machine = runner.machine()
    before = load_json(out / "commands.json") or {}
    earlier = ((load_json(out / "success.json") or {}).get("meta") or {}).get("reproduce")
    prior = earlier.split(" && ") if earlier else []
    started = time.time()
    for name in args.stages:
        print(f"== {name}", flush=True)
        STAGES[name].run(args, out)
    commands = load_json(out / "commands.json") or {}
    by_output: dict[str, list[str]] = {}
    for name in args.stages:
        by_output.setdefault(output_name(name, args), []).append(name)
    written = []
    for output, stages in by_output.items():
        ran = commands.get(output, [])
        reproduced_by = [runner.reproduce(argv, stages)]
        if output == "success":  # its runs add up over commands, and so do the commands that made them
            kept, reproduced_by = list(dict.fromkeys(ran)), list(dict.fromkeys(prior + reproduced_by))
        else:  # any other file is this command's alone
            kept = ran[len(before.get(output, [])):]
        renderer = next((s for s in stages if STAGES[s].render is not None), output)
        if runner.stamp(out / f"{output}.json", renderer, machine, kept, reproduced_by, started):
            written.append(output)
    return written


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser().parse_args(argv)
    try:
        unknown = [s for s in args.stages if s not in STAGES]
        if unknown:
            raise UsageError(f"unknown stage {unknown[0]!r}: choose from {', '.join(STAGES)}")
        if args.out is None:
            if not (args.render_only and args.update_results):
                raise UsageError("--out DIR is required (only --render-only --update-results works without it)")
            report.update_results(None, None)
            print("re-rendered benchmarks/RESULTS.md and benchmarks/pages/ from benchmarks/results/")
            return 0
        runner.STAGE_TIMEOUT_S["s"] = args.stage_timeout_s
        out = args.out.resolve()
        out.mkdir(parents=True, exist_ok=True)
        written = None if args.render_only else run_stages(args, argv, out)
        text = report.render_results(report.load_results(out))
        (out / "results.md").write_text(text)
        print("\n" + text)
        if args.update_results:
            copied = report.update_results(out, written)
            print(f"copied {', '.join(copied) or 'nothing'} into benchmarks/results/; "
                  f"re-rendered benchmarks/RESULTS.md and benchmarks/pages/")
    except UsageError as err:
        print(f"run_all.py: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
