"""benchmarks/run_all.py renders its tables from the stages' JSON files and keeps RESULTS.md in step (no GPU)."""

import argparse
import importlib
import json
import shutil
import sys
from pathlib import Path

import pytest

from tests.helpers import ROOT
BENCHMARKS = ROOT / "benchmarks"
DATA = ROOT / "tests" / "data" / "run_all"


@pytest.fixture
def run_all(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    return importlib.import_module("run_all")


@pytest.fixture
def stored(run_all):
    return run_all.load_results(DATA)


def _row(text: str, first_cell: str) -> str:
    """The table row of ``text`` whose first cell is ``first_cell``."""
    rows = [line for line in text.splitlines() if line.startswith(f"| {first_cell} |")]
    assert len(rows) == 1, f"no single row {first_cell!r} in:\n{text}"
    return rows[0]


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip("|").split("|")]


def test_every_stage_with_a_table_has_stored_data(run_all, stored):
    rendered = {name for name, stage in run_all.STAGES.items() if stage.render is not None}
    assert rendered <= set(stored), f"no tests/data/run_all file for {sorted(rendered - set(stored))}"


def test_env_tables_carry_the_stored_numbers(run_all, stored):
    env = run_all.render_block("env", stored["env"])
    # 1.23M: 0.62x classic (2.0M) below one, 1.2x the sensor-on classic, 10.0x MuJoCo's default options
    assert _cells(_row(env, "256")) == ["256", "1.23M", "4.4 s", "0.62x", "1.2x", "0.123M", "10.0x"]
    assert _cells(_row(env, "65,536"))[:5] == ["65,536", "43.2M", "5.6 s", "21.6x", "43.2x"]
    assert "12 threads, 768 rollouts of 200 steps): 2.00M steps/s" in env
    assert "42% of the steps in contact): 0.27 mm on average, 12.3 mm at worst" in env
    variants = run_all.render_block("env_variants", stored["env_variants"])
    assert _cells(_row(variants, "2 iterations, warm start, no touch sensor")) == [
        "2 iterations, warm start, no touch sensor", "`iter=2,on=warmstart`", "0.400M", "5.00M"]
    assert _cells(_row(variants, "1 iteration, no warm start, no touch sensor (as shipped)"))[2:] == [
        "0.612M (1.53x)", "7.00M (1.40x)"]
    profile = run_all.render_block("env_profile", stored["env_profile"])
    assert _cells(_row(profile, "env as shipped")) == ["env as shipped", "256", "187", "301 us", "355 us", "3 / 1"]


def test_learner_tables_carry_the_stored_numbers(run_all, stored):
    tp = run_all.render_block("throughput", stored["throughput"])
    assert _cells(_row(tp, "SAN")) == ["SAN", "256", "76.5k", "2,392", "21.2 s"]
    assert _cells(_row(tp, "MLP")) == ["MLP", "1,024", "322k", "2,516", "19.8 s"]
    comp = run_all.render_block("compile", stored["compile"])
    assert "| default | warm | - | 0.2 | 7.7 | 0.6 | 8.6 s | 0.121 s | +0.0% | 99.3k |" in comp
    assert "| no_autotune | cold | exit code 1 |" in comp
    scan = run_all.render_block("scan", stored["scan"])
    # no stored ratio: time(16) / time(1) from the chunk times
    assert _cells(_row(scan, "16")) == ["16", "0.150 s", "1.50", "683k", "21.3k", "100 MiB", "70.0 s"]
    ex = run_all.render_block("exec", stored["exec"])
    assert _cells(_row(ex, "JAX (gpu)")) == ["JAX (gpu)", "Test Card 7", "0.235 ms", "0.346 ms", "6.1e-7"]


def test_success_tables_and_median(run_all, stored):
    data = stored["success"]
    text = run_all.render_block("success", data)
    assert _cells(_row(text, "SAN seed 1")) == ["SAN seed 1", "44.4 s (cold)", "120.0 s", "50.0 s", "4.00M",
                                                "0.980 / 0.960 / 1.30 mm"]
    assert "not reached in 100 s of training (300.0 s wall)" in _row(text, "SAN seed 3")
    assert "10.24M at the end" in _row(text, "MLP seed 1")
    # the seed that never got there counts as slower than all: median of (120, 200, inf) = 200
    assert "2 of 3 seeds reached 0.95 (reached and held); median wall-clock 200.0 s" in text
    compile_view = run_all.render_block("success", data, "compile")
    assert _cells(_row(compile_view, "SAN seed 2")) == ["SAN seed 2", "warm", "6.6 s"]
    curve = run_all.render_block("success", data, "curve")
    assert _cells(_row(curve, "4.00M")) == ["4.00M", "0.971 / 0.955 (120 s)"]
    heads = {h[0]: h for h in run_all.headline_success(data)}
    assert heads["compile, warm cache (train.py, SAN)"][1:] == ("6.6-6.9 s", "<= 10 s", "yes")
    with pytest.raises(run_all.UsageError):
        run_all.render_block("success", data, "nope")


def test_median_not_reached_when_most_seeds_fail(run_all, stored):
    data = json.loads(json.dumps(stored["success"]))
    data["runs"][1].update(wall_s=None, train_s=None, env_steps=None)
    text = run_all.render_block("success", data)
    assert "1 of 3 seeds reached 0.95 (reached and held); median wall-clock not reached" in text
    assert run_all.headline_success(data)[0][3] == "no"


def test_other_tables_carry_the_stored_numbers(run_all, stored):
    base = run_all.render_block("baseline", stored["baseline"])
    assert _cells(_row(base, "100 s")) == ["100 s", "4,100", "100", "0.020", "0.000", "150 mm"]
    assert "reached 0.017, held 0.002 (median final distance 89 mm)" in base
    assert "not reached within 300 s" in base
    energy = run_all.render_block("energy", stored["energy"])
    assert _cells(_row(energy, "spikes per action, layer 1 / layer 2"))[1] == "91.3 / 62.5"
    assert _cells(_row(energy, "energy at 4.6 pJ/MAC and 0.9 pJ/AC"))[1:] == ["108.8 nJ", "347.4 nJ"]
    imu = run_all.render_block("imu", stored["imu"])
    assert _cells(_row(imu, "success rate (within 5 mm during the hold)"))[1] == "0.92"
    assert _cells(_row(imu, "tracking error during holds, median / p95"))[1] == "1.22 / 2.56 mm"
    broad = run_all.render_block("broad", stored["broad"])
    assert _cells(_row(broad, "trial_B")) == ["trial_B", "800", "2.05", "1.88"]
    assert "| **mean (degrees)** | - | **1.64** | **1.67** |" in broad
    assert "mean kalman 1.31, vqf 1.29 degrees" in broad


def test_block_carries_meta_and_commands(run_all, stored):
    text = run_all.render_block("scan", stored["scan"])
    assert text.startswith("card Test Card 7; CPU Test CPU, 3 cores; jax 9.9; 2030-01-02.")
    assert "Reproduce: `python benchmarks/run_all.py --out DIR --stages scan`, which runs:" in text
    assert "\n    python benchmarks/scan.py --json DIR/scan.json\n" in text


def test_summary_has_one_row_per_headline(run_all, stored):
    summary = run_all.render_summary(stored)
    row = _row(summary, "MJX env steps/s, 256 envs")
    assert _cells(row)[:6] == ["MJX env steps/s, 256 envs", "1.23M", ">= 1M", "yes", "Test Card 7", "2030-01-02"]
    assert _cells(_row(summary, "scan time(16) / time(1), matmuls `highest`"))[1:4] == ["1.50", "<= 2.0", "yes"]
    assert _cells(_row(summary, "SAN per action, numpy, batch 1, median"))[1:4] == ["0.041 ms", "<= 0.05 ms (CPU)", "yes"]


PAGE = """# Title

Prose before, kept as it is.

<!-- rendered: scan -->
stale table
<!-- /rendered -->

Prose between | with a pipe.

<!-- rendered: success:curve -->
<!-- /rendered -->

<!-- rendered: summary -->
old
<!-- /rendered -->
Prose after.
"""


def test_block_replacement_keeps_the_prose_and_is_idempotent(run_all, stored):
    once = run_all.replace_blocks(PAGE, stored)
    assert "stale table" not in once and "\nold\n" not in once
    assert once.startswith("# Title\n\nProse before, kept as it is.\n\n<!-- rendered: scan -->\n")
    assert "\n\nProse between | with a pipe.\n\n" in once and once.endswith("\nProse after.\n")
    assert run_all.render_block("scan", stored["scan"]) in once
    assert run_all.render_block("success", stored["success"], "curve") in once
    assert run_all.replace_blocks(once, stored) == once
    with pytest.raises(run_all.UsageError):
        run_all.replace_blocks("<!-- rendered: nothing_here -->\n<!-- /rendered -->\n", stored)


def test_update_results_copies_the_new_files_and_rerenders(run_all, tmp_path, monkeypatch, capsys):
    results, page, out = tmp_path / "results", tmp_path / "RESULTS.md", tmp_path / "out"
    results.mkdir()
    out.mkdir()
    shutil.copy(DATA / "scan.json", results / "scan.json")
    shutil.copy(DATA / "success.json", results / "success.json")
    page.write_text(PAGE)
    monkeypatch.setattr(run_all, "RESULTS_DIR", results)
    monkeypatch.setattr(run_all, "RESULTS_MD", page)
    monkeypatch.setattr(run_all, "ROOT", tmp_path)
    fresh = json.loads((DATA / "scan.json").read_text())
    fresh["rows"][1]["chunk_s"] = 0.25  # a rerun: time(16) / time(1) = 2.50
    (out / "scan.json").write_text(json.dumps(fresh))
    assert run_all.main(["--out", str(out), "--render-only", "--update-results"]) == 0
    assert json.loads((results / "scan.json").read_text())["rows"][1]["chunk_s"] == 0.25
    text = page.read_text()
    assert "| 16 | 0.250 s | 2.50 |" in text and "Prose before, kept as it is." in text
    assert "| 16 | 0.250 s | 2.50 |" in (out / "results.md").read_text()
    assert run_all.main(["--render-only", "--update-results"]) == 0  # from the committed files alone
    assert page.read_text() == text


def test_committed_results_render_into_results_md(run_all):
    """benchmarks/RESULTS.md holds exactly what its committed JSON files render (rerun: --render-only --update-results)."""
    page = (BENCHMARKS / "RESULTS.md").read_text()
    assert run_all.replace_blocks(page, run_all.load_results(BENCHMARKS / "results")) == page
    names = {m.group(2).partition(":")[0] for m in run_all.BLOCK.finditer(page)}
    assert names - {"summary"} == set(run_all.load_results(BENCHMARKS / "results"))  # every file has its block


def test_reproduce_command_names_only_its_stages(run_all):
    argv = ["--out", "/somewhere/bench", "--stages", "success", "mlp", "--seeds", "1", "--update-results",
            "--train-args", "--network-precision", "default"]
    assert run_all._reproduce(argv, ["mlp"]) == (
        "python benchmarks/run_all.py --out DIR --stages mlp --seeds 1 --train-args --network-precision default")


def test_user_errors_end_in_one_line(run_all, tmp_path, capsys):
    assert run_all.main(["--out", str(tmp_path), "--stages", "nope"]) == 2
    assert run_all.main(["--stages", "env"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("run_all.py: error: ") for line in err)


def test_collect_success_reads_the_run_folders(run_all, tmp_path):
    run = tmp_path / "runs" / "snn_seed4"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"actor": "snn", "seed": 4, "time_budget_s": 90.0}))
    (run / "summary.json").write_text(json.dumps({"compile_s": 12.5, "wall_s": 99.0, "env_steps": 2_560_000,
                                                  "first_success": {"wall_s": 97.5, "train_s": 61.0, "env_steps": 2_560_000}}))
    (run / "cache.txt").write_text("warm")
    (run / "log.csv").write_text("chunk,env_steps,wall_s,train_s,env_steps_per_s,updates_per_s,eval_reached_rate,eval_held_rate\n"
                                 "1,64000,20.0,1.0,70000,2200,,\n2,128000,21.0,2.0,80000,2400,0.5,0.25\n"
                                 "3,192000,22.0,3.0,90000,2600,,\n")
    run_all.collect_success(tmp_path)
    (row,) = json.loads((tmp_path / "success.json").read_text())["runs"]
    assert (row["cache"], row["wall_s"], row["budget_s"], row["env_steps_per_s"], row["updates_per_s"]) == (
        "warm", 97.5, 90.0, 80000.0, 2400.0)
    assert row["curve"] == [{"env_steps": 128000, "wall_s": 21.0, "train_s": 2.0, "reached_rate": 0.5, "held_rate": 0.25}]


def test_evaluate_stage_evaluates_the_returned_policy(run_all, tmp_path):
    """A run folder with only its policy/ gets eval.json, and success.json picks it up."""
    released = ROOT / "checkpoints" / "reacher3d_snn"
    run = tmp_path / "runs" / "snn_seed1"
    shutil.copytree(released, run / "policy", ignore=shutil.ignore_patterns("*.png", "*.csv", "README.md"))
    (run / "config.json").write_text(json.dumps({"actor": "snn", "seed": 1}))
    (run / "summary.json").write_text(json.dumps({"compile_s": 1.0, "wall_s": 2.0, "env_steps": 64000}))
    run_all.run_evaluate(argparse.Namespace(eval_episodes=4), tmp_path)
    result = json.loads((run / "eval.json").read_text())
    assert result["episodes"] == 4
    assert 0.0 <= result["held_rate"] <= result["reached_rate"] <= 1.0
    assert json.loads((tmp_path / "success.json").read_text())["runs"][0]["eval"]["episodes"] == 4


def test_a_new_stage_is_one_registry_entry(run_all, tmp_path, monkeypatch):
    """A one-script stage: runs() fills in its JSON path, main() stamps the meta and renders the table."""
    script = tmp_path / "peers.py"
    script.write_text("import json, sys\njson.dump({'rows': [{'name': 'ppo', 'steps_per_s': 4242.0}]}, "
                      "open(sys.argv[sys.argv.index('--json') + 1], 'w'))\n")
    stage = run_all.Stage("peers.py: a peer trainer", run_all.runs(str(script), "--json", "{json}"),
                          lambda d: run_all.markdown_table(["name", "steps/s"], [[r["name"], f"{r['steps_per_s']:.0f}"]
                                                                                   for r in d["rows"]]))
    monkeypatch.setitem(run_all.STAGES, "peers", stage)
    monkeypatch.setattr(run_all, "_machine", lambda: {"date": "2030-01-02", "card": "Test Card 7"})
    out = tmp_path / "out"
    assert run_all.main(["--out", str(out), "--stages", "peers"]) == 0
    meta = json.loads((out / "peers.json").read_text())["meta"]
    assert meta["stage"] == "peers" and meta["card"] == "Test Card 7"
    assert meta["commands"] == [f"python {script} --json DIR/peers.json"]
    assert meta["reproduce"] == "python benchmarks/run_all.py --out DIR --stages peers"
    assert "| ppo | 4242 |" in (out / "results.md").read_text()


def test_success_runs_add_up_over_commands(run_all, tmp_path, monkeypatch):
    """Seeds trained by two commands stay in one success.json whose meta names both commands."""
    monkeypatch.setattr(run_all, "_machine", lambda: {"date": "2030-01-02", "card": "Test Card 7"})

    def fake_train(args, out, seed, actor):  # what train.py leaves, without training
        run = out / "runs" / f"{actor}_seed{seed}"
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"actor": actor, "seed": seed}))
        (run / "summary.json").write_text(json.dumps({"compile_s": 1.0, "wall_s": 9.0 + seed, "env_steps": 64000,
                                                      "first_success": {"wall_s": 8.0 + seed, "train_s": 4.0,
                                                                        "env_steps": 64000}}))
        run_all._run([sys.executable, "-c", "pass"], out, "success")
        run_all.collect_success(out)

    monkeypatch.setattr(run_all, "_train", fake_train)
    out = tmp_path / "out"
    for seed in ("1", "2"):
        assert run_all.main(["--out", str(out), "--stages", "success", "--seeds", seed]) == 0
    data = json.loads((out / "success.json").read_text())
    assert [r["seed"] for r in data["runs"]] == [1, 2]
    assert data["meta"]["reproduce"] == ("python benchmarks/run_all.py --out DIR --stages success --seeds 1 && "
                                         "python benchmarks/run_all.py --out DIR --stages success --seeds 2")
    assert "median wall-clock 9.5 s" in (out / "results.md").read_text()


def test_peers_table_carries_the_stored_numbers(run_all, stored):
    """The peers stage renders through benchmarks/peers.py: time to 0.95 and the ratio to our SAN."""
    text = run_all.render_block("peers", stored["peers"])
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "**50 s** to 0.95" in rows["snntd3_jax SAN (TD3)"]
    assert "2.00x" in rows["Brax PPO"] and "learning_rate=0.0003" in rows["Brax PPO"]


def test_peers_runs_only_when_named(run_all):
    assert run_all.STAGES["peers"].opt_in
    assert "peers" not in run_all._parser().parse_args(["--out", "x"]).stages


def test_sim2sim_tables_carry_the_stored_numbers(run_all, stored):
    """benchmarks/sim2sim.py's tables: rates per backend, agreement counts, divergence; the headline row."""
    data = stored["sim2sim"]
    text = run_all.render_block("sim2sim", data)
    assert sum(set(line) <= set("|-: ") and "---" in line for line in text.splitlines()) == 4  # four tables
    assert _cells(_row(text, "held rate")) == ["held rate", "0.930", "0.920"]
    assert _cells(_row(text, "failed (non-finite physics)")) == ["failed (non-finite physics)", "0", "1"]
    assert _cells(_row(text, "reached")) == ["reached", "190", "3", "2", "5", "0.975"]
    assert _cells(_row(text, "held")) == ["held", "180", "6", "4", "10", "0.950"]
    assert _cells(_row(text, "500")) == ["500", "3.1e-3", "2.5e-1", "1.5e+0"]
    assert _cells(_row(text, "`fingertip_to_target_x20`"))[1:] == ["9.8e-3", "2.1e-1", "2.5e+0"]
    assert "median 0.0123 mm, p95 0.5678 mm, max 12.345 mm" in text
    assert "at some step: 42 (median first step 137)" in text and "0.123% (in 7 episodes)" in text
    (head,) = run_all.headline_sim2sim(data)
    assert head[0].startswith("sim-to-sim, 200 identical episodes") and head[1] == "0.930 / 0.920, same in 0.950"
    summary = run_all.render_summary(stored)
    assert "| 0.930 / 0.920, same in 0.950 |" in summary


def test_classic_step_table_carries_the_stored_numbers(run_all, stored):
    text = run_all.render_block("classic_step", stored["classic_step"])
    rows = {_cells(line)[0]: _cells(line)[1:] for line in text.splitlines() if line.startswith("| ") and "us |" in line}
    assert list(rows.values()) == [["4.3 us", "8.5 us", "0.5x"], ["100.0 us", "40.0 us", "2.5x"],
                                   ["110.0 us", "44.0 us", "2.5x"], ["150.0 us", "60.0 us", "2.5x"]]
    assert "Median over 3 interleaved rounds of 500 steps" in text and "SB3's `DummyVecEnv`" in text
    no_sb3 = {**stored["classic_step"], "layers": ["mj_step", "raw"], "sb3_installed": False}
    text = run_all.render_block("classic_step", no_sb3)
    assert "stable-baselines3 not installed" in text and "Monitor" not in text


def _stage_commands(run_all, tmp_path, monkeypatch, *stages):
    """The (name, command) each of ``stages`` would run with run_all's default options."""
    seen = []
    monkeypatch.setattr(run_all, "_run", lambda cmd, out, name, **kw: seen.append((name, [str(c) for c in cmd])))
    args = run_all._parser().parse_args(["--out", str(tmp_path)])
    for stage in stages:
        run_all.STAGES[stage].run(args, tmp_path)
    return seen


def test_new_stages_run_their_scripts_with_the_documented_options(run_all, tmp_path, monkeypatch):
    (s_name, s_cmd), (c_name, c_cmd) = _stage_commands(run_all, tmp_path, monkeypatch, "sim2sim", "classic_step")
    assert s_name == "sim2sim" and s_cmd[1].endswith("benchmarks/sim2sim.py")
    assert s_cmd[2:] == ["--checkpoint", "checkpoints/reacher3d_snn", "--episodes", "1000", "--seed", "777",
                         "--json", str(tmp_path / "sim2sim.json")]
    assert c_name == "classic_step" and c_cmd[2:] == ["--json", str(tmp_path / "classic_step.json")]


def test_recipe_table_and_headline_carry_the_stored_numbers(run_all, stored):
    data = stored["recipe"]
    text = run_all.render_block("recipe", data)
    assert "| default | 1 | cold | 150 s | 70 s | 60 s | not in 60 s of training | - | 5.00M | 0.969 / 0.928 |" in text
    assert "| fast | 2 | cold | 58 s | 21 s | 30 s | **56 s** | 9.00M | 9.00M | 0.970 / 0.955 |" in text
    assert "failed: ValueError: bad option" in text
    rows = {r[0]: r for r in run_all.headline_recipe(data)}
    # median of 50 s, 58 s and a failed seed (never reached): 58 s, and not met since a seed failed
    assert rows["train.py to 0.95, cold cache, start to exit, `fast`, median"][1:] == (
        "58 s (2 of 3 seeds reached)", "<= 60 s, 3 seeds", "no")
    assert rows["train.py to 0.95, cold cache, start to exit, `default`, median"][1] == "not reached (0 of 1 seeds reached)"
    # warm starts are their own row: under 30 s, but two seeds are not the three the target asks for
    assert rows["train.py to 0.95, warm cache, start to exit, `fast`, median"][1:] == (
        "26 s (2 of 2 seeds reached)", "<= 30 s, 3 seeds", "no")
    assert "| fast | 5 | warm, executable cache | 28 s | 2 s |" in text
    assert "`default`, median" not in " ".join(r for r in rows if "warm" in r)
    assert run_all.STAGES["recipe"].opt_in


def test_recipe_rows_from_several_hosts_name_their_host(run_all, stored):
    data = {**stored["recipe"], "rows": [{**r, "host": 1 + i % 2} for i, r in enumerate(stored["recipe"]["rows"])]}
    text = run_all.render_block("recipe", data)
    assert "| host | candidate | seed |" in text and "| 2 | fast | 1 | cold | 50 s |" in text


def test_peers_headline_is_the_ratio_to_the_fastest_brax_peer(run_all, stored):
    (measure, value, target, met), = run_all.headline_peers(stored["peers"])
    assert value == "50 s / 100 s (Brax PPO): ours 2.00x sooner" and target == ">= 5x sooner" and met == "no"
    slower = json.loads(json.dumps(stored["peers"]))
    next(r for r in slower["runs"] if r["name"] == "snn")["success"]["wall_s"] = 150.0
    assert run_all.headline_peers(slower)[0][1] == "150 s / 100 s (Brax PPO): Brax PPO 1.50x sooner"


def test_env_solver_stage_runs_the_cg_variant(run_all, stored, tmp_path, monkeypatch):
    text = run_all.render_block("env_solver", stored["env_solver"])
    assert "| 1 iteration, no warm start, no touch sensor, solver=cg | `solver=cg` | 0.770M |" in text
    seen = _stage_commands(run_all, tmp_path, monkeypatch, "env_solver")
    assert seen[0][0] == "env_solver" and seen[0][1][2:] == [
        "--envs", "256", "--variant", "", "--variant", "solver=cg", "--json", str(tmp_path / "env_solver.json")]


def test_sb3_stages_probe_settings_and_run_only_when_named(run_all, stored, tmp_path, monkeypatch):
    (b_name, b_cmd), (c_name, c_cmd) = _stage_commands(run_all, tmp_path, monkeypatch, "baseline", "sb3_control")
    assert b_cmd[1].endswith("benchmarks/sb3_baseline.py") and b_cmd[2:5] == ["--probe-settings", "--budget-s", "1800"]
    assert c_cmd[1].endswith("benchmarks/sb3_env_control.py") and c_cmd[-2:] == ["--json", str(tmp_path / "sb3_control.json")]
    assert run_all.STAGES["baseline"].opt_in and run_all.STAGES["sb3_control"].opt_in
    text = run_all.render_block("sb3_control", stored["sb3_control"])
    assert "| 1 | Reacher3D-v0 | 90.0 | 8,100 | 90 s | 3 |" in text and "medians: 0.90." in text


def test_posture_table_and_headline_carry_the_stored_numbers(run_all, stored):
    block = run_all.render_block("posture", stored["posture"])
    assert "| `release` | elbow_up | 55 deg | 2/2 | 2/2 | 0.5 mm | 0.00 s |" in block
    assert "| `release` | elbow_up | 60 deg | 0/2 | 0/2 | 7.0 mm | - |" in block
    assert "| 60 deg | -3.14, -1.90, 1.68 | 7.7 mm |" in block
    # only 60 deg lies beyond the elbow-up pose's reach (7.7 mm > 5 mm); 55 deg is reached from both
    assert run_all.headline_posture(stored["posture"]) == [
        ("targets at 60 deg held, from the elbow-up posture / from rest (release)", "0/2 / 2/2", "-", "-")]


def test_concurrent_compile_headline_reads_the_run_time_cost_from_the_warm_rows(run_all):
    """A cold row's chunk is timed while other variants may still compile on the GPU; the warm rows decide."""
    def row(variant, phase, total, chunk):
        return {"variant": variant, "phase": phase, "total_s": total, "chunk_s": chunk}

    data = {"concurrent": True, "num_envs": 256, "rows": [
        row("default", "cold", 86.0, 0.76), row("fast", "cold", 48.0, 1.07), row("level", "cold", 83.0, 0.77),
        row("default", "warm", 6.6, 0.76), row("fast", "warm", 6.6, 0.80), row("level", "warm", 6.7, 0.75)]}
    ((measure, value, _, _),) = run_all.headline_compile(data)
    assert value == "86.0 s / 6.6 s" and "level, 83.0 s" in measure  # fast: +5.3% warm, over the 5% allowed
    data["rows"][4]["chunk_s"] = 0.79  # +3.9% warm: within it, though its cold timing was 41% slower
    assert "fast, 48.0 s" in run_all.headline_compile(data)[0][0]
    cold_only = {**data, "rows": data["rows"][:3]}  # without warm rows the cold timings are all there is
    assert "level, 83.0 s" in run_all.headline_compile(cold_only)[0][0]


def test_compile_stage_writes_the_file_its_name_says(run_all):
    parse = run_all._parser().parse_args
    assert run_all._output("compile", parse(["--out", "d", "--stages", "compile"])) == "compile"
    assert run_all._output("compile", parse(["--out", "d", "--compile-concurrent"])) == "compile_concurrent"
    named = parse(["--out", "d", "--compile-concurrent", "--compile-name", "compile_levers"])
    assert run_all._output("compile", named) == "compile_levers"


def test_recipe_stage_writes_the_file_its_name_says(run_all, monkeypatch, tmp_path):
    parse = run_all._parser().parse_args
    assert run_all._output("recipe", parse(["--out", "d", "--stages", "recipe"])) == "recipe"
    named = parse(["--out", "d", "--stages", "recipe", "--recipe-name", "recipe_triton"])
    assert run_all._output("recipe", named) == "recipe_triton"
    seen = []
    monkeypatch.setattr(run_all, "_run", lambda cmd, out, name: seen.append((cmd, name)))
    run_all.run_recipe(named, tmp_path)
    (cmd, name), = seen
    assert name == "recipe_triton" and cmd[cmd.index("--json") + 1] == str(tmp_path / "recipe_triton.json")
    assert cmd[cmd.index("--out") + 1] == str(tmp_path / "recipe_triton_runs")  # the policies stay with the results
    assert cmd[cmd.index("--cache") + 1] == "cold" and not any(w.startswith("--extra") for w in cmd)


def test_recipe_stage_passes_a_shared_cache_and_extra_options_on(run_all, monkeypatch, tmp_path):
    args = run_all._parser().parse_args(["--out", "d", "--stages", "recipe", "--recipe-cache", "warm",
                                         "--recipe-extra=--executable-cache"])
    seen = []
    monkeypatch.setattr(run_all, "_run", lambda cmd, out, name: seen.append(cmd))
    run_all.run_recipe(args, tmp_path)
    (cmd,), = [seen]
    assert cmd[cmd.index("--cache") + 1] == "warm" and "--extra=--executable-cache" in cmd
    probe = importlib.import_module("recipe_probe")  # the probe parses the words as run_all passes them
    words = [str(w) for w in cmd[cmd.index("--candidate"):]]
    assert probe.main([*words, "--list"]) == {}


def test_env_linalg_headline_gives_the_unrolled_step_and_its_gain(run_all, stored):
    data = stored["env_linalg"]
    (label, value, target, met), = run_all.headline_env_linalg(data)
    unrolled = next(r for r in data["rows"] if r["variant"] == "linalg=unrolled" and r["num_envs"] == 256)
    library = next(r for r in data["rows"] if r["variant"] == "linalg=library" and r["num_envs"] == 256)
    assert value.startswith(run_all.mega(unrolled["steps_per_s"]))
    assert f"{unrolled['steps_per_s'] / library['steps_per_s']:.2f}x" in value
    assert met == ("yes" if unrolled["steps_per_s"] >= 1e6 else "no") and target == ">= 1M"
    slower = {**data, "rows": [{**r, "steps_per_s": r["steps_per_s"] / 2} for r in data["rows"]]}
    assert run_all.headline_env_linalg(slower)[0][3] == "no"


def test_recipe_table_accounts_for_the_run_outside_training(run_all, stored):
    row = {**stored["recipe"]["rows"][1], "process_wall_s": 58.0, "run_wall_s": 50.0, "compile_s": 20.0, "train_s": 20.0,
           "eval_s": 3.0, "setup_s": 1.0, "init_s": 0.5, "write_s": 2.0}
    text = run_all.render_block("recipe", {**stored["recipe"], "rows": [row]})
    assert "| 3.0 s | 7.0 s (1.0, 0.5, 2.0) | 8.0 s |" in text  # evaluations, the rest with its parts, outside
    older = {k: v for k, v in row.items() if k not in ("setup_s", "init_s", "write_s")}
    assert "| 3.0 s | 7.0 s | 8.0 s |" in run_all.render_block("recipe", {**stored["recipe"], "rows": [older]})


def test_scan_stage_with_a_candidate_takes_its_config_and_a_file_of_its_own(run_all, monkeypatch, tmp_path):
    parse = run_all._parser().parse_args
    seen = []
    monkeypatch.setattr(run_all, "_run", lambda cmd, out, name: seen.append((cmd, name)))
    plain, fast = parse(["--out", "d", "--stages", "scan"]), parse(["--out", "d", "--stages", "scan", "--scan-candidate", "fast"])
    assert run_all._output("scan", plain) == "scan" and run_all._output("scan", fast) == "scan_fast"
    run_all.run_scan(fast, tmp_path)
    (cmd, name), = seen
    assert name == "scan_fast" and cmd[cmd.index("--candidate") + 1] == "fast"
    assert "--num-envs" not in cmd and "--network-precision" not in cmd  # the candidate's own
