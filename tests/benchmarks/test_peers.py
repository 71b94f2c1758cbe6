"""benchmarks/peers.py: the table and plot from its JSON, and a CPU smoke run of the whole driver."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from benchmarks import peers
from benchmarks.runner import child_environment
from tests.helpers import ROOT


def _run(name, curve, **extra):
    return {"name": name, "overrides": extra.pop("overrides", {}), "budget_s": 600.0, "card": "test card",
            "compile_s": 12.5, "env_steps_per_s": 80_000.0, "curve": curve, **peers.summarise(curve), **extra}


def test_summary_table_and_plot(tmp_path):
    point = lambda t, steps, reached, held: {"wall_s": t, "env_steps": steps, "reached": reached, "held": held}  # noqa: E731
    snn = _run("snn", [point(40, 1e6, 0.8, 0.7), point(50, 2e6, 0.97, 0.96)])
    ppo = _run("brax_ppo", [point(60, 5e6, 0.9, 0.5), point(100, 9e6, 0.96, 0.951)], overrides={"learning_rate": 3e-4})
    sac = _run("brax_sac", [point(30, 1e5, 0.5, 0.2), point(600, 3e6, 0.93, 0.9), point(610, 3.1e6, 0.92, 0.94)])
    assert snn["success"]["wall_s"] == 50 and ppo["success"]["wall_s"] == 100 and sac["success"] is None
    assert sac["best"]["wall_s"] == 610  # the best lower rate (0.92 against 0.90)
    data = {"date": "d", "card": "test card", "budget_s": 600.0, "command": "python benchmarks/peers.py", "runs": [snn, ppo, sac],
            "sweeps": {"brax_ppo": [ppo, {"name": "brax_ppo", "overrides": {"num_envs": 1024}, "budget_s": 180.0,
                                          "error": "exit 1 after 3s", "curve": []}]}, "sweep_budget_s": 180.0}
    text = peers.render_markdown(data)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "**50 s** to 0.95" in rows["snntd3_jax SAN (TD3)"] and "2.00M" in rows["snntd3_jax SAN (TD3)"]
    assert "2.00x" in rows["Brax PPO"] and "learning_rate=0.0003" in rows["Brax PPO"]
    assert "not in 600 s; best reached 0.920, held 0.940 at 610 s" in rows["Brax SAC"]
    assert "failed: exit 1 after 3s" in text and "Sweep of Brax PPO, 180 s each" in text
    peers.plot([data, data], tmp_path / "held.png")
    # training rate between the first and last scoring, the scoring between them left out
    curve = [{"wall_s": 10.0, "env_steps": 500, "eval_s": 1.0}, {"wall_s": 31.0, "env_steps": 2500, "eval_s": 2.0}]
    assert peers.steady_rate(curve) == pytest.approx(2000 / 20.0) and peers.steady_rate(curve[:1]) is None
    assert (tmp_path / "held.png").stat().st_size > 1000


def test_usage_error_is_one_line():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "peers.py"), "--smoke"], capture_output=True, text=True,
                          env=child_environment())
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["peers.py: error: --json FILE is required (or --render FILES)"]


@pytest.mark.slow  # trains each contender, Brax PPO and SAC included, for a few chunks
def test_smoke_run_scores_every_contender_on_the_same_targets(tmp_path):
    """The driver end to end on the CPU: our SAN is added as the reference, Brax SAC trains and is scored."""
    out = tmp_path / "peers.json"
    # The workers inherit XLA_FLAGS from conftest.py (backend optimisation off): compile is nearly
    # all of a 1 s budget, and nothing here compares figures.
    proc = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "peers.py"), "--smoke", "--contenders", "brax_sac", "--budget-s", "1",
         "--json", str(out), "--markdown", str(tmp_path / "peers.md"), "--plot", str(tmp_path / "peers.png")],
        capture_output=True, text=True, cwd=ROOT, timeout=900, env=child_environment(),
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    data = json.loads(out.read_text())
    assert [r["name"] for r in data["runs"]] == ["snn", "brax_sac"]
    for run in data["runs"]:
        assert run["curve"], run["name"]
        assert run["eval_seed"] == data["runs"][0]["eval_seed"] and run["eval_episodes"] == peers.SMOKE["eval_episodes"]
        assert all(0 <= p["held"] <= p["reached"] <= 1 for p in run["curve"])  # held implies reached
        assert run["curve"][-1]["env_steps"] > 0 and run["compile_s"] > 0 and run["card"]
    assert "Brax SAC" in (tmp_path / "peers.md").read_text() and (tmp_path / "peers.png").is_file()


def test_our_contenders_take_train_options_and_brax_keeps_its_own(monkeypatch, tmp_path):
    assert peers.ours_overrides("--n-step 1 --triton-gemm true") == {"n_step": 1, "triton_gemm": True}
    # as in train.py, a number of envs alone brings the batch, updates and chunk scaled to it
    assert peers.ours_overrides("--num-envs 256 --batch-size 1024") == {
        "num_envs": 256, "batch_size": 1024, "updates_per_iter": 2, "iters_per_chunk": 400}
    for bad, says in (("--no-such-option 1", "not train.py options"), ("--n-step three", "expected a whole number"),
                      ("--actor mlp", "the actor is the contender's"), ("--num-envs 0", "num_envs")):
        with pytest.raises(peers.PeersError, match=says):
            peers.ours_overrides(bad)
    seen = {}

    def fake_contender(name, overrides, budget_s, *rest):  # records what each contender would have run with
        seen[name] = overrides
        return {"name": name, "overrides": overrides, "budget_s": budget_s, "error": "not run here", "curve": []}

    monkeypatch.setattr(peers, "_run_contender", fake_contender)
    args = peers.build_parser().parse_args(["--contenders", "snn", "mlp", "brax_ppo", "--ours-options", "--n-step 3",
                                            "--json", str(tmp_path / "p.json"), "--budget-s", "1"])
    peers.drive(args)
    assert seen == {"snn": {"n_step": 3}, "mlp": {"n_step": 3}, "brax_ppo": {}}


def test_compile_levers_are_the_configs_for_ours_and_the_flags_for_brax():
    def levers(name, overrides, *flags):
        return peers.compile_levers(name, overrides, peers.build_parser().parse_args(["--json", "x", *flags]))

    # ours run as train.py runs their config: the defaults' float32 physics and Triton off, or the recipe's
    assert levers("snn", {}, "--matmul-precision", "default", "--peer-triton-gemm", "true") == ("highest", False)
    assert levers("mlp", {"triton_gemm": True, "matmul_precision": "high"}) == ("high", True)
    # Brax's follow the flags, Triton on unless asked otherwise
    assert levers("brax_ppo", {}) == ("highest", True)
    assert levers("brax_sac", {}, "--matmul-precision", "default", "--peer-triton-gemm", "false") == ("default", False)
