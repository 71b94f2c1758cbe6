"""benchmarks/run_all.py over the registry of benchmarks/stages.py: the tables, headlines and pages
rendered from the stages' JSON files, and the commands each stage runs (no GPU)."""

import argparse
import json
import shutil
import sys

import pytest

from benchmarks import cli_runs, headlines, recipe_probe, report, run_all, runner, stages
from benchmarks._tables import mega
from tests.helpers import ROOT

BENCHMARKS = ROOT / "benchmarks"
DATA = ROOT / "tests" / "data" / "run_all"


@pytest.fixture
def stored():
    return report.load_results(DATA)


def _row(text: str, first_cell: str) -> str:
    """The table row of ``text`` whose first cell is ``first_cell``."""
    rows = [line for line in text.splitlines() if line.startswith(f"| {first_cell} |")]
    assert len(rows) == 1, f"no single row {first_cell!r} in:\n{text}"
    return rows[0]


def _cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip("|").split("|")]


def test_every_stage_with_a_table_has_stored_data(stored):
    rendered = {name for name, stage in stages.STAGES.items() if stage.render is not None}
    assert rendered <= set(stored), f"no tests/data/run_all file for {sorted(rendered - set(stored))}"


def test_the_registry_is_consistent():
    """Every stage that renders has a page; every stage writes a file some stage renders; every headline
    of the stored files is of a known measure, whose page exists."""
    for name, stage in stages.STAGES.items():
        assert (stage.page in stages.PAGES) == (stage.render is not None), name
        assert stage.render is not None or stages.STAGES[stage.output].render is not None, name
    assert {m.page for m in headlines.MEASURES.values()} <= set(stages.PAGES)
    assert {s.page for s in stages.STAGES.values() if s.page} == set(stages.PAGES)  # no page without a stage


def test_a_script_stage_runs_its_script_and_renders_with_it(tmp_path, monkeypatch):
    from benchmarks import classic_step

    (name, cmd), = _stage_commands(tmp_path, monkeypatch, "classic_step")
    assert name == "classic_step" and cmd[1] == str(BENCHMARKS / "classic_step.py")
    stage = stages.STAGES["classic_step"]
    assert stage.render is classic_step.render_markdown and stage.page == "baseline" and stage.output is None


def test_env_tables_carry_the_stored_numbers(stored):
    env = report.render_block("env", stored["env"])
    # 1.23M: 0.62x classic (2.0M) below one, 1.2x the sensor-on classic, 10.0x MuJoCo's default options
    assert _cells(_row(env, "256")) == ["256", "1.23M", "4.4 s", "0.62x", "1.2x", "0.123M", "10.0x"]
    assert _cells(_row(env, "65,536"))[:5] == ["65,536", "43.2M", "5.6 s", "21.6x", "43.2x"]
    assert "12 threads, 768 rollouts of 200 steps): 2.00M steps/s" in env
    assert "42% of the steps in contact): 0.27 mm on average, 12.3 mm at worst" in env
    variants = report.render_block("env_variants", stored["env_variants"])
    assert _cells(_row(variants, "2 iterations, warm start, no touch sensor")) == [
        "2 iterations, warm start, no touch sensor", "`iter=2,on=warmstart`", "0.400M", "5.00M"]
    assert _cells(_row(variants, "1 iteration, no warm start, no touch sensor (as shipped)"))[2:] == [
        "0.612M (1.53x)", "7.00M (1.40x)"]
    profile = report.render_block("env_profile", stored["env_profile"])
    assert _cells(_row(profile, "env as shipped")) == ["env as shipped", "256", "187", "301 us", "355 us", "3 / 1"]


def test_learner_tables_carry_the_stored_numbers(stored):
    tp = report.render_block("throughput", stored["throughput"])
    assert _cells(_row(tp, "SAN")) == ["SAN", "256", "76.5k", "2,392", "21.2 s"]
    assert _cells(_row(tp, "MLP")) == ["MLP", "1,024", "322k", "2,516", "19.8 s"]
    comp = report.render_block("compile", stored["compile"])
    assert "| default | warm | - | 0.2 | 7.7 | 0.6 | 8.6 s | 0.121 s | +0.0% | 99.3k |" in comp
    assert "| no_autotune | cold | exit code 1 |" in comp
    scan = report.render_block("scan", stored["scan"])
    # no stored ratio: time(16) / time(1) from the chunk times
    assert _cells(_row(scan, "16")) == ["16", "0.150 s", "1.50", "683k", "21.3k", "100 MiB", "70.0 s"]
    ex = report.render_block("exec", stored["exec"])
    assert _cells(_row(ex, "JAX (gpu)")) == ["JAX (gpu)", "Test Card 7", "0.235 ms", "0.346 ms", "6.1e-7"]


def test_success_tables_and_median(stored):
    data = stored["success"]
    text = report.render_block("success", data)
    assert _cells(_row(text, "SAN seed 1")) == ["SAN seed 1", "44.4 s (cold)", "120.0 s", "50.0 s", "4.00M",
                                                "0.980 / 0.960 / 1.30 mm"]
    assert "not reached in 100 s of training (300.0 s wall)" in _row(text, "SAN seed 3")
    assert "10.24M at the end" in _row(text, "MLP seed 1")
    # the seed that never got there counts as slower than all: median of (120, 200, inf) = 200
    assert "2 of 3 seeds reached 0.95 (reached and held); median wall-clock 200.0 s" in text
    compile_view = report.render_block("success", data, "compile")
    assert _cells(_row(compile_view, "SAN seed 2")) == ["SAN seed 2", "warm", "6.6 s"]
    curve = report.render_block("success", data, "curve")
    assert _cells(_row(curve, "4.00M")) == ["4.00M", "0.971 / 0.955 (120 s)"]
    heads = {h.measure: h for h in headlines.success(data)}
    assert (heads["compile"].value, heads["compile"].rank, heads["compile"].met) == ("44.4 s / 6.6-6.9 s", 44.4, True)
    assert heads["to_095"].value == "200.0 s, median of 3 seeds (2 of 3 reached)" and heads["to_095"].met is False
    with pytest.raises(runner.UsageError):
        report.render_block("success", data, "nope")


def test_median_not_reached_when_most_seeds_fail(stored):
    data = json.loads(json.dumps(stored["success"]))
    data["runs"][1].update(wall_s=None, train_s=None, env_steps=None)
    text = report.render_block("success", data)
    assert "1 of 3 seeds reached 0.95 (reached and held); median wall-clock not reached" in text
    assert headlines.success(data)[0].met is False and headlines.success(data)[0].rank == float("inf")


def test_other_tables_carry_the_stored_numbers(stored):
    base = report.render_block("baseline", stored["baseline"])
    assert _cells(_row(base, "100 s")) == ["100 s", "4,100", "100", "0.020", "0.000", "150 mm"]
    assert "reached 0.017, held 0.002 (median final distance 89 mm)" in base
    assert "not reached within 300 s" in base
    energy = report.render_block("energy", stored["energy"])
    assert _cells(_row(energy, "spikes per action, layer 1 / layer 2"))[1] == "91.3 / 62.5"
    assert _cells(_row(energy, "energy at 4.6 pJ/MAC and 0.9 pJ/AC"))[1:] == ["108.8 nJ", "347.4 nJ"]
    imu = report.render_block("imu", stored["imu"])
    assert _cells(_row(imu, "success rate (within 5 mm during the hold)"))[1] == "0.92"
    assert _cells(_row(imu, "tracking error during holds, median / p95"))[1] == "1.22 / 2.56 mm"
    broad = report.render_block("broad", stored["broad"])
    assert _cells(_row(broad, "trial_B")) == ["trial_B", "800", "2.05", "1.88"]
    assert "| **mean (degrees)** | - | **1.64** | **1.67** |" in broad
    assert "mean kalman 1.31, vqf 1.29 degrees" in broad


def test_block_carries_meta_and_commands(stored):
    text = report.render_block("scan", stored["scan"])
    assert text.startswith("card Test Card 7; CPU Test CPU, 3 cores; jax 9.9; 2030-01-02.")
    assert "Reproduce: `python benchmarks/run_all.py --out DIR --stages scan`, which runs:" in text
    assert "\n    python benchmarks/scan.py --json DIR/scan.json\n" in text


def test_summary_keeps_the_best_figure_per_measure_and_links_its_page(stored):
    summary = report.render_summary(stored)
    # env.json's 1.23M beats env_linalg.json's 1.02M: one row, with the better file's card and date
    row = _row(summary, "[MJX env steps/s, 256 envs](pages/env.md)")
    assert _cells(row) == ["[MJX env steps/s, 256 envs](pages/env.md)", "1.23M", ">= 1M", "yes", "Test Card 7", "2030-01-02"]
    assert _cells(_row(summary, "[scan of N members: time / time(1 member)](pages/scan.md)"))[1:4] == [
        "1.50 at 16; matmuls `highest`", "<= 2.0", "yes"]
    assert _cells(_row(summary, "[SAN per action, numpy, batch 1, median](pages/exec.md)"))[1:4] == [
        "0.041 ms", "<= 0.05 ms (CPU)", "yes"]
    # two recipe candidates measure the cold start: the faster median is the row (58 s), not the failed one
    assert _cells(_row(summary, "[train.py to 0.95, start to exit, cold cache, median of a recipe's seeds](pages/recipe.md)")
                  )[1] == "58 s, `fast` (2 of 3 seeds reached)"
    labels = [_cells(line)[0] for line in summary.splitlines()[2:]]
    assert labels == [f"[{m.label}](pages/{m.page}.md)" for m in headlines.MEASURES.values()]  # MEASURES' order
    plain = report.render_summary(stored, link=None)
    assert "| MJX env steps/s, 256 envs | 1.23M |" in plain and "](pages/" not in plain


def test_best_takes_the_smaller_rank_then_the_newer_file():
    head = lambda value, rank: headlines.Headline("exec", value, rank)  # noqa: E731
    old, new = {"date": "2026-01-01"}, {"date": "2026-02-01"}
    assert headlines.best([(head("a", 2.0), new), (head("b", 1.0), old)])["exec"][0].value == "b"
    assert headlines.best([(head("a", 1.0), old), (head("b", 1.0), new)])["exec"][0].value == "b"
    with pytest.raises(ValueError, match="unknown measure"):
        headlines.best([(headlines.Headline("nope", "x", 0.0), old)])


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


def test_block_replacement_keeps_the_prose_and_is_idempotent(stored):
    once = report.replace_blocks(PAGE, stored)
    assert "stale table" not in once and "\nold\n" not in once
    assert once.startswith("# Title\n\nProse before, kept as it is.\n\n<!-- rendered: scan -->\n")
    assert "\n\nProse between | with a pipe.\n\n" in once and once.endswith("\nProse after.\n")
    assert report.render_block("scan", stored["scan"]) in once
    assert report.render_block("success", stored["success"], "curve") in once
    assert report.replace_blocks(once, stored) == once
    with pytest.raises(runner.UsageError):
        report.replace_blocks("<!-- rendered: nothing_here -->\n<!-- /rendered -->\n", stored)


def test_update_results_copies_the_new_files_and_rerenders_pages_and_summary(tmp_path, monkeypatch):
    results, pages, summary, out = tmp_path / "results", tmp_path / "pages", tmp_path / "RESULTS.md", tmp_path / "out"
    for folder in (results, pages, out):
        folder.mkdir()
    shutil.copy(DATA / "scan.json", results / "scan.json")
    shutil.copy(DATA / "success.json", results / "success.json")
    (pages / "scan.md").write_text(PAGE)
    summary.write_text("# R\n\n<!-- rendered: summary -->\n<!-- /rendered -->\n\n<!-- rendered: pages -->\n<!-- /rendered -->\n")
    monkeypatch.setattr(report, "RESULTS_DIR", results)
    monkeypatch.setattr(report, "PAGES_DIR", pages)
    monkeypatch.setattr(report, "RESULTS_MD", summary)
    monkeypatch.setattr(report, "PAGES", {"scan": stages.Page("Scans", "members in one program")})
    fresh = json.loads((DATA / "scan.json").read_text())
    fresh["rows"][1]["chunk_s"] = 0.25  # a rerun: time(16) / time(1) = 2.50
    (out / "scan.json").write_text(json.dumps(fresh))
    assert run_all.main(["--out", str(out), "--render-only", "--update-results"]) == 0
    assert json.loads((results / "scan.json").read_text())["rows"][1]["chunk_s"] == 0.25
    text = (pages / "scan.md").read_text()
    assert "| 16 | 0.250 s | 2.50 |" in text and "Prose before, kept as it is." in text
    assert "| 16 | 0.250 s | 2.50 |" in (out / "results.md").read_text()
    top = summary.read_text()
    assert "| 2.50 at 16; matmuls `highest` | <= 2.0 | no |" in top  # the summary follows the new file
    assert "- [Scans](pages/scan.md): members in one program (`scan`, `success`)." in top
    assert run_all.main(["--render-only", "--update-results"]) == 0  # from the committed files alone
    assert (pages / "scan.md").read_text() == text and summary.read_text() == top


def test_committed_results_render_into_the_pages_and_results_md():
    """The pages and RESULTS.md hold exactly what the committed JSON files render (rerun:
    python benchmarks/run_all.py --render-only --update-results); every file shows on a page."""
    results = report.load_results(BENCHMARKS / "results")
    shown = []
    for name in stages.PAGES:
        text = (BENCHMARKS / "pages" / f"{name}.md").read_text()
        assert report.replace_blocks(text, results) == text, name
        assert "](../RESULTS.md)" in text, f"{name}.md links back to the summary"
        shown += report.page_files(text)
    assert set(shown) == set(results)
    top = (BENCHMARKS / "RESULTS.md").read_text()
    assert report.replace_blocks(top, results) == top
    assert {m.group(2) for m in report.BLOCK.finditer(top)} == {"summary", "pages"}
    table = top.split("<!-- rendered: summary -->")[1].split("<!-- /rendered -->")[0]
    assert 10 <= len([line for line in table.splitlines() if line.startswith("| [")]) <= 17  # one screen
    assert "benchmarks/pages/recipe.md" in (ROOT / "snntd3_jax" / "config.py").read_text()  # the presets' page


def test_reproduce_command_names_only_its_stages():
    argv = ["--out", "/somewhere/bench", "--stages", "success", "mlp", "--seeds", "1", "--update-results",
            "--train-args", "--network-precision", "default"]
    assert runner.reproduce(argv, ["mlp"]) == (
        "python benchmarks/run_all.py --out DIR --stages mlp --seeds 1 --train-args --network-precision default")


def test_user_errors_end_in_one_line(tmp_path, capsys):
    assert run_all.main(["--out", str(tmp_path), "--stages", "nope"]) == 2
    assert run_all.main(["--stages", "env"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("run_all.py: error: ") for line in err)


def test_collect_success_reads_the_run_folders(tmp_path):
    run = tmp_path / "runs" / "snn_seed4"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"actor": "snn", "seed": 4, "time_budget_s": 90.0}))
    (run / "summary.json").write_text(json.dumps({"compile_s": 12.5, "wall_s": 99.0, "env_steps": 2_560_000,
                                                  "first_success": {"wall_s": 97.5, "train_s": 61.0, "env_steps": 2_560_000}}))
    (run / "cache.txt").write_text("warm")
    (run / "log.csv").write_text("chunk,env_steps,wall_s,train_s,env_steps_per_s,updates_per_s,eval_reached_rate,eval_held_rate\n"
                                 "1,64000,20.0,1.0,70000,2200,,\n2,128000,21.0,2.0,80000,2400,0.5,0.25\n"
                                 "3,192000,22.0,3.0,90000,2600,,\n")
    cli_runs.collect_success(tmp_path)
    (row,) = json.loads((tmp_path / "success.json").read_text())["runs"]
    assert (row["cache"], row["wall_s"], row["budget_s"], row["env_steps_per_s"], row["updates_per_s"]) == (
        "warm", 97.5, 90.0, 80000.0, 2400.0)
    assert row["curve"] == [{"env_steps": 128000, "wall_s": 21.0, "train_s": 2.0, "reached_rate": 0.5, "held_rate": 0.25}]


def test_evaluate_stage_evaluates_the_returned_policy(tmp_path):
    """A run folder with only its policy/ gets eval.json, and success.json picks it up."""
    released = ROOT / "checkpoints" / "reacher3d_snn"
    run = tmp_path / "runs" / "snn_seed1"
    shutil.copytree(released, run / "policy", ignore=shutil.ignore_patterns("*.png", "*.csv", "README.md"))
    (run / "config.json").write_text(json.dumps({"actor": "snn", "seed": 1}))
    (run / "summary.json").write_text(json.dumps({"compile_s": 1.0, "wall_s": 2.0, "env_steps": 64000}))
    cli_runs.run_evaluate(argparse.Namespace(eval_episodes=4), tmp_path)
    result = json.loads((run / "eval.json").read_text())
    assert result["episodes"] == 4
    assert 0.0 <= result["held_rate"] <= result["reached_rate"] <= 1.0
    assert json.loads((tmp_path / "success.json").read_text())["runs"][0]["eval"]["episodes"] == 4


def test_a_new_stage_is_one_registry_entry(tmp_path, monkeypatch):
    """A one-script stage: script_run fills in its JSON path, main() stamps the meta, renders the table and
    puts its headline in the summary."""
    from benchmarks._tables import markdown_table

    script = tmp_path / "live.py"
    script.write_text("import json, sys\njson.dump({'rows': [{'name': 'ppo', 'ms': 0.04}]}, "
                      "open(sys.argv[sys.argv.index('--json') + 1], 'w'))\n")
    stage = stages.Stage("live", "live.py: a latency", runner.script_run(str(script), "--json", "{json}", name="live"),
                         lambda d: markdown_table(["name", "ms"], [[r["name"], f"{r['ms']:.3f}"] for r in d["rows"]]),
                         headline=lambda d: [headlines.Headline("exec", f"{d['rows'][0]['ms']:.3f} ms", 0.04, True)],
                         page="exec")
    monkeypatch.setitem(stages.STAGES, "live", stage)
    monkeypatch.setattr(runner, "machine", lambda: {"date": "2030-01-02", "card": "Test Card 7"})
    out = tmp_path / "out"
    assert run_all.main(["--out", str(out), "--stages", "live"]) == 0
    meta = json.loads((out / "live.json").read_text())["meta"]
    assert meta["stage"] == "live" and meta["card"] == "Test Card 7"
    assert meta["commands"] == [f"python {script} --json DIR/live.json"]
    assert meta["reproduce"] == "python benchmarks/run_all.py --out DIR --stages live"
    results = (out / "results.md").read_text()
    assert "| ppo | 0.040 |" in results and "| SAN per action, numpy, batch 1, median | 0.040 ms |" in results


def test_success_runs_add_up_over_commands(tmp_path, monkeypatch):
    """Seeds trained by two commands stay in one success.json whose meta names both commands."""
    monkeypatch.setattr(runner, "machine", lambda: {"date": "2030-01-02", "card": "Test Card 7"})

    def fake_train(args, out, seed, actor):  # what train.py leaves, without training
        run = out / "runs" / f"{actor}_seed{seed}"
        run.mkdir(parents=True)
        (run / "config.json").write_text(json.dumps({"actor": actor, "seed": seed}))
        (run / "summary.json").write_text(json.dumps({"compile_s": 1.0, "wall_s": 9.0 + seed, "env_steps": 64000,
                                                      "first_success": {"wall_s": 8.0 + seed, "train_s": 4.0,
                                                                        "env_steps": 64000}}))
        runner.run_command([sys.executable, "-c", "pass"], out, "success")
        cli_runs.collect_success(out)

    monkeypatch.setattr(cli_runs, "train", fake_train)
    out = tmp_path / "out"
    for seed in ("1", "2"):
        assert run_all.main(["--out", str(out), "--stages", "success", "--seeds", seed]) == 0
    data = json.loads((out / "success.json").read_text())
    assert [r["seed"] for r in data["runs"]] == [1, 2]
    assert data["meta"]["reproduce"] == ("python benchmarks/run_all.py --out DIR --stages success --seeds 1 && "
                                         "python benchmarks/run_all.py --out DIR --stages success --seeds 2")
    assert "median wall-clock 9.5 s" in (out / "results.md").read_text()


def test_peers_table_carries_the_stored_numbers(stored):
    """The peers stage renders through benchmarks/peers.py: time to 0.95 and the ratio to our SAN."""
    text = report.render_block("peers", stored["peers"])
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "**50 s** to 0.95" in rows["snntd3_jax SAN (TD3)"]
    assert "2.00x" in rows["Brax PPO"] and "learning_rate=0.0003" in rows["Brax PPO"]
    local = {**stored["peers"], "command": "python benchmarks/peers.py --budget-s 9 --json /tmp/x1/peers.json --plot /tmp/x1/p.png"}
    assert "    python benchmarks/peers.py --budget-s 9 --json DIR/peers.json --plot DIR/p.png\n" in report.render_block("peers", local)


def test_peers_runs_only_when_named():
    assert stages.STAGES["peers"].opt_in
    assert "peers" not in run_all.build_parser().parse_args(["--out", "x"]).stages


def test_sim2sim_tables_carry_the_stored_numbers(stored):
    """benchmarks/sim2sim_table.py's tables: rates per backend, agreement counts, divergence; the headline row."""
    data = stored["sim2sim"]
    text = report.render_block("sim2sim", data)
    assert sum(set(line) <= set("|-: ") and "---" in line for line in text.splitlines()) == 4  # four tables
    assert _cells(_row(text, "held rate")) == ["held rate", "0.930", "0.920"]
    assert _cells(_row(text, "failed (non-finite physics)")) == ["failed (non-finite physics)", "0", "1"]
    assert _cells(_row(text, "reached")) == ["reached", "190", "3", "2", "5", "0.975"]
    assert _cells(_row(text, "held")) == ["held", "180", "6", "4", "10", "0.950"]
    assert _cells(_row(text, "500")) == ["500", "3.1e-3", "2.5e-1", "1.5e+0"]
    assert _cells(_row(text, "`fingertip_to_target_x20`"))[1:] == ["9.8e-3", "2.1e-1", "2.5e+0"]
    assert "median 0.0123 mm, p95 0.5678 mm, max 12.345 mm" in text
    assert "at some step: 42 (median first step 137)" in text and "0.123% (in 7 episodes)" in text
    (head,) = headlines.sim2sim(data)
    assert head.measure == "sim2sim" and head.value == "0.930 / 0.920, same in 0.950 of 200"
    assert "| 0.930 / 0.920, same in 0.950 of 200 |" in report.render_summary(stored)


def test_classic_step_table_carries_the_stored_numbers(stored):
    text = report.render_block("classic_step", stored["classic_step"])
    rows = {_cells(line)[0]: _cells(line)[1:] for line in text.splitlines() if line.startswith("| ") and "us |" in line}
    assert list(rows.values()) == [["4.3 us", "8.5 us", "0.5x"], ["100.0 us", "40.0 us", "2.5x"],
                                   ["110.0 us", "44.0 us", "2.5x"], ["150.0 us", "60.0 us", "2.5x"]]
    assert "Median over 3 interleaved rounds of 500 steps" in text and "SB3's `DummyVecEnv`" in text
    no_sb3 = {**stored["classic_step"], "layers": ["mj_step", "raw"], "sb3_installed": False}
    text = report.render_block("classic_step", no_sb3)
    assert "stable-baselines3 not installed" in text and "Monitor" not in text


def _stage_commands(tmp_path, monkeypatch, *names, argv=()):
    """The (name, command) each stage of ``names`` would run with run_all's options ``argv``."""
    seen = []
    record = lambda cmd, out, name, **kw: seen.append((name, [str(c) for c in cmd]))  # noqa: E731
    monkeypatch.setattr(stages, "run_command", record)  # the stages' own run functions
    monkeypatch.setattr(runner, "run_command", record)  # script_run's
    args = run_all.build_parser().parse_args(["--out", str(tmp_path), *argv])
    for name in names:
        stages.STAGES[name].run(args, tmp_path)
    return seen


def test_new_stages_run_their_scripts_with_the_documented_options(tmp_path, monkeypatch):
    (s_name, s_cmd), (c_name, c_cmd) = _stage_commands(tmp_path, monkeypatch, "sim2sim", "classic_step")
    assert s_name == "sim2sim" and s_cmd[1].endswith("benchmarks/sim2sim_table.py")
    assert s_cmd[2:] == ["--checkpoint", "checkpoints/reacher3d_snn", "--episodes", "1000", "--seed", "777",
                         "--json", str(tmp_path / "sim2sim.json")]
    assert c_name == "classic_step" and c_cmd[2:] == ["--json", str(tmp_path / "classic_step.json")]


def test_peers_stage_passes_its_levers_and_scoring_grid(tmp_path, monkeypatch):
    argv = ("--peers-contenders", "snn", "brax_ppo", "--peers-budget-s", "90", "--peers-matmul-precision", "default",
            "--peers-triton-gemm", "false", "--peers-eval-interval-s", "5")
    ((name, cmd),) = _stage_commands(tmp_path, monkeypatch, "peers", argv=argv)
    assert name == "peers" and cmd[1].endswith("benchmarks/peers.py")
    flags = dict(zip(cmd[2:], cmd[3:]))
    assert (flags["--budget-s"], flags["--matmul-precision"], flags["--peer-triton-gemm"]) == ("90.0", "default", "false")
    assert flags["--eval-interval-s"] == "5.0"
    ((_, default),) = _stage_commands(tmp_path, monkeypatch, "peers")
    assert dict(zip(default[2:], default[3:]))["--eval-interval-s"] == "15.0"  # peers.py's own default grid


def test_recipe_table_and_headline_carry_the_stored_numbers(stored):
    data = stored["recipe"]
    text = report.render_block("recipe", data)
    assert "| default | 1 | cold | 150 s | 70 s | 60 s | not in 60 s of training | - | 5.00M | 0.969 / 0.928 |" in text
    assert "| fast | 2 | cold | 58 s | 21 s | 30 s | **56 s** | 9.00M | 9.00M | 0.970 / 0.955 |" in text
    assert "failed: ValueError: bad option" in text
    heads = [(h.measure, h.value, h.met) for h in headlines.recipe(data)]
    # median of 50 s, 58 s and a failed seed (never reached): 58 s, and not met since a seed failed
    assert ("recipe_cold", "58 s, `fast` (2 of 3 seeds reached)", False) in heads
    assert ("recipe_cold", "not reached, `default` (0 of 1 seeds reached)", False) in heads
    # warm starts are their own measure: two seeds are not the three the target asks for
    assert ("recipe_warm", "26 s, `fast` (2 of 2 seeds reached)", False) in heads
    # in the summary, a recipe confirmed on 3 seeds goes before a faster one of fewer seeds
    three = {**data["rows"][0], "candidate": "three", "reached_095": True, "process_wall_s": 40.0, "cache": "cold"}
    rows = [{**three, "seed": s} for s in range(3)] + [{**three, "candidate": "lucky", "process_wall_s": 20.0}]
    found = [(h, {"date": "2026-12-24"}) for h in headlines.recipe({**data, "rows": rows})]
    assert headlines.best(found)["recipe_cold"][0].value == "40 s, `three` (3 of 3 seeds reached)"
    assert "| fast | 5 | warm, executable cache | 28 s | 2 s |" in text
    assert not any("default" in value for measure, value, _ in heads if measure == "recipe_warm")
    assert stages.STAGES["recipe"].opt_in


def test_recipe_rows_from_several_hosts_name_their_host(stored):
    data = {**stored["recipe"], "rows": [{**r, "host": 1 + i % 2} for i, r in enumerate(stored["recipe"]["rows"])]}
    text = report.render_block("recipe", data)
    assert "| host | candidate | seed |" in text and "| 2 | fast | 1 | cold | 50 s |" in text


def test_peers_headline_is_the_ratio_to_the_fastest_brax_peer(stored):
    (head,) = headlines.peers(stored["peers"])
    assert (head.measure, head.value, head.rank, head.met) == ("peers", "50 s / 100 s (Brax PPO): ours 2.00x sooner", -2.0, False)
    slower = json.loads(json.dumps(stored["peers"]))
    next(r for r in slower["runs"] if r["name"] == "snn")["success"]["wall_s"] = 150.0
    (head,) = headlines.peers(slower)
    assert head.value == "150 s / 100 s (Brax PPO): Brax PPO 1.50x sooner" and head.rank == pytest.approx(-100 / 150)


def test_peers_headline_without_a_finished_peer_is_a_bound_that_meets_only_against_every_peer(stored):
    ours = next(r for r in stored["peers"]["runs"] if r["name"] == "snn")
    sac = {"name": "brax_sac", "success": None, "best": {"held_rate": 0.949}}
    ppo = {**sac, "name": "brax_ppo"}
    only_sac = {**stored["peers"], "budget_s": 240.0, "runs": [ours, sac]}
    (head,) = headlines.peers(only_sac)  # SAC's miss says nothing of PPO, the faster peer
    assert head.value == "50 s / Brax SAC not in 240 s: ours >= 4.8x sooner (not every peer raced)" and not head.met
    finished = [(h, {"date": "2026-12-25"}) for h in headlines.peers([stored["peers"], only_sac])]
    assert headlines.best(finished)["peers"][0].value.startswith("50 s / 100 s (Brax PPO)")
    (head,) = headlines.peers({**only_sac, "budget_s": 300.0, "runs": [ours, ppo, sac]})
    assert head.value == "50 s / Brax PPO and Brax SAC not in 300 s: ours >= 6.0x sooner" and head.met
    (head,) = headlines.peers({**only_sac, "runs": [{**ours, "success": None}, sac]})
    assert head.value == "not reached / Brax SAC not in 240 s" and not head.met


def test_peers_stage_writes_the_file_its_name_says(tmp_path, monkeypatch):
    parse = run_all.build_parser().parse_args
    assert stages.output_name("peers", parse(["--out", "d"])) == "peers"
    ((name, cmd),) = _stage_commands(tmp_path, monkeypatch, "peers", argv=["--peers-name", "peers_sac"])
    assert name == "peers_sac" and cmd[cmd.index("--json") + 1] == str(tmp_path / "peers_sac.json")
    assert cmd[cmd.index("--plot") + 1] == str(tmp_path / "peers_sac.png")


def test_env_solver_stage_runs_the_cg_variant(stored, tmp_path, monkeypatch):
    text = report.render_block("env_solver", stored["env_solver"])
    assert "| 1 iteration, no warm start, no touch sensor, solver=cg | `solver=cg` | 0.770M |" in text
    seen = _stage_commands(tmp_path, monkeypatch, "env_solver")
    assert seen[0][0] == "env_solver" and seen[0][1][2:] == [
        "--envs", "256", "--variant", "", "--variant", "solver=cg", "--json", str(tmp_path / "env_solver.json")]


def test_sb3_stages_probe_settings_and_run_only_when_named(stored, tmp_path, monkeypatch):
    (b_name, b_cmd), (c_name, c_cmd) = _stage_commands(tmp_path, monkeypatch, "baseline", "sb3_control")
    assert b_cmd[1].endswith("benchmarks/sb3_baseline.py") and b_cmd[2:5] == ["--probe-settings", "--budget-s", "1800"]
    assert c_cmd[1].endswith("benchmarks/sb3_env_control.py") and c_cmd[-2:] == ["--json", str(tmp_path / "sb3_control.json")]
    assert stages.STAGES["baseline"].opt_in and stages.STAGES["sb3_control"].opt_in
    text = report.render_block("sb3_control", stored["sb3_control"])
    assert "| 1 | Reacher3D-v0 | 90.0 | 8,100 | 90 s | 3 |" in text and "medians: 0.90." in text


def test_posture_table_and_headline_carry_the_stored_numbers(stored):
    block = report.render_block("posture", stored["posture"])
    assert "| `release` | elbow_up | 55 deg | 2/2 | 2/2 | 0.5 mm | 0.00 s |" in block
    assert "| `release` | elbow_up | 60 deg | 0/2 | 0/2 | 7.0 mm | - |" in block
    assert "| 60 deg | -3.14, -1.90, 1.68 | 7.7 mm |" in block
    # only 60 deg lies beyond the elbow-up pose's reach (7.7 mm > 5 mm); 55 deg is reached from both
    assert headlines.posture(stored["posture"]) == [headlines.Headline("posture", "0/2 / 2/2 at 60 deg (`release`)", 0.0)]


def test_the_fastest_cheap_compile_lever_reads_the_run_time_cost_from_the_warm_rows():
    """A cold row's chunk is timed while other variants may still compile on the GPU; the warm rows decide."""
    from benchmarks import compile_time

    def row(variant, phase, total, chunk):
        return {"variant": variant, "phase": phase, "total_s": total, "chunk_s": chunk}

    data = {"concurrent": True, "num_envs": 256, "rows": [
        row("default", "cold", 86.0, 0.76), row("fast", "cold", 48.0, 1.07), row("level", "cold", 83.0, 0.77),
        row("default", "warm", 6.6, 0.76), row("fast", "warm", 6.6, 0.80), row("level", "warm", 6.7, 0.75)]}
    lever, timed = compile_time.fastest_cheap_lever(data)
    assert (lever["variant"], timed) == ("level", "warm")  # fast: +5.3% warm, over the 5% allowed
    assert compile_time.render_markdown(data).endswith("(run times of the warm rows): level, 83.0 s.")
    data["rows"][4]["chunk_s"] = 0.79  # +3.9% warm: within it, though its cold timing was 41% slower
    assert compile_time.fastest_cheap_lever(data)[0]["variant"] == "fast"
    cold_only = {**data, "rows": data["rows"][:3]}  # without warm rows the cold timings are all there is
    assert compile_time.fastest_cheap_lever(cold_only) == (data["rows"][2], "cold")


def test_compile_stage_writes_the_file_its_name_says():
    parse = run_all.build_parser().parse_args
    assert stages.output_name("compile", parse(["--out", "d", "--stages", "compile"])) == "compile"
    assert stages.output_name("compile", parse(["--out", "d", "--compile-concurrent"])) == "compile_concurrent"
    named = parse(["--out", "d", "--compile-concurrent", "--compile-name", "compile_levers"])
    assert stages.output_name("compile", named) == "compile_levers"


def test_recipe_stage_writes_the_file_its_name_says(monkeypatch, tmp_path):
    parse = run_all.build_parser().parse_args
    assert stages.output_name("recipe", parse(["--out", "d", "--stages", "recipe"])) == "recipe"
    named = parse(["--out", "d", "--stages", "recipe", "--recipe-name", "recipe_triton"])
    assert stages.output_name("recipe", named) == "recipe_triton"
    (name, cmd), = _stage_commands(tmp_path, monkeypatch, "recipe", argv=["--recipe-name", "recipe_triton"])
    assert name == "recipe_triton" and cmd[cmd.index("--json") + 1] == str(tmp_path / "recipe_triton.json")
    assert cmd[cmd.index("--out") + 1] == str(tmp_path / "recipe_triton_runs")  # the policies stay with the results
    assert cmd[cmd.index("--cache") + 1] == "cold" and not any(w.startswith("--extra") for w in cmd)


def test_posture_and_following_stages_write_the_files_their_name_says(monkeypatch, tmp_path):
    parse = run_all.build_parser().parse_args
    plain = parse(["--out", "d"])
    assert (stages.output_name("posture", plain), stages.output_name("following", plain)) == ("posture", "following")
    named = parse(["--out", "d", "--posture-name", "posture_trap"])
    assert (stages.output_name("posture", named), stages.output_name("following", named)) == (
        "posture_trap", "posture_trap_following")
    seen = _stage_commands(tmp_path, monkeypatch, "posture", "following",
                           argv=["--posture-name", "posture_trap", "--candidates", "a=RUN/policy"])
    assert [name for name, _ in seen] == ["posture_trap", "posture_trap_following"]
    for name, cmd in seen:
        assert cmd[cmd.index("--json") + 1] == str(tmp_path / f"{name}.json") and "a=RUN/policy" in cmd
    assert "--seed" not in seen[1][1]  # following.py's own episodes unless a seed is given
    (_, cmd), = _stage_commands(tmp_path, monkeypatch, "following", argv=["--following-seed", "4343",
                                                                          "--following-episodes", "1024"])
    assert cmd[cmd.index("--seed") + 1] == "4343" and cmd[cmd.index("--episodes") + 1] == "1024"


def test_recipe_stage_passes_a_shared_cache_and_extra_options_on(monkeypatch, tmp_path):
    (_, cmd), = _stage_commands(tmp_path, monkeypatch, "recipe", argv=["--recipe-cache", "warm",
                                                                       "--recipe-extra=--executable-cache"])
    assert cmd[cmd.index("--cache") + 1] == "warm" and "--extra=--executable-cache" in cmd
    words = cmd[cmd.index("--candidate"):]  # the probe parses the words as run_all passes them
    assert recipe_probe.main([*words, "--list"]) == {}


def test_env_linalg_headline_gives_the_unrolled_step_and_its_gain(stored):
    data = stored["env_linalg"]
    (head,) = headlines.env_linalg(data)
    unrolled = next(r for r in data["rows"] if r["variant"] == "linalg=unrolled" and r["num_envs"] == 256)
    library = next(r for r in data["rows"] if r["variant"] == "linalg=library" and r["num_envs"] == 256)
    assert head.measure == "env_256" and head.value.startswith(mega(unrolled["steps_per_s"]))
    assert f"{unrolled['steps_per_s'] / library['steps_per_s']:.2f}x" in head.value
    assert head.met == (unrolled["steps_per_s"] >= 1e6) and head.rank == -unrolled["steps_per_s"]
    slower = {**data, "rows": [{**r, "steps_per_s": r["steps_per_s"] / 2} for r in data["rows"]]}
    assert headlines.env_linalg(slower)[0].met is False


def test_recipe_table_accounts_for_the_run_outside_training(stored):
    row = {**stored["recipe"]["rows"][1], "process_wall_s": 58.0, "run_wall_s": 50.0, "compile_s": 20.0, "train_s": 20.0,
           "eval_s": 3.0, "setup_s": 1.0, "init_s": 0.5, "write_s": 2.0}
    text = report.render_block("recipe", {**stored["recipe"], "rows": [row]})
    assert "| 3.0 s | 7.0 s (1.0, 0.5, 2.0) | 8.0 s |" in text  # evaluations, the rest with its parts, outside
    older = {k: v for k, v in row.items() if k not in ("setup_s", "init_s", "write_s")}
    assert "| 3.0 s | 7.0 s | 8.0 s |" in report.render_block("recipe", {**stored["recipe"], "rows": [older]})
    newer = {**row, "prepare_s": 0.4, "hooks_s": 1.5, "unclocked_s": 0.6}  # runs that clock these too
    assert "| 7.0 s (1.0, 0.5, 2.0; 0.4, 1.5, 0.6) |" in report.render_block("recipe", {**stored["recipe"], "rows": [newer]})


def test_scan_stage_with_a_candidate_takes_its_config_and_a_file_of_its_own(monkeypatch, tmp_path):
    parse = run_all.build_parser().parse_args
    plain, fast = parse(["--out", "d", "--stages", "scan"]), parse(["--out", "d", "--stages", "scan", "--scan-candidate", "fast"])
    assert stages.output_name("scan", plain) == "scan" and stages.output_name("scan", fast) == "scan_fast"
    (name, cmd), = _stage_commands(tmp_path, monkeypatch, "scan", argv=["--scan-candidate", "fast"])
    assert name == "scan_fast" and cmd[cmd.index("--candidate") + 1] == "fast"
    assert "--num-envs" not in cmd and "--network-precision" not in cmd  # the candidate's own


def test_startup_table_carries_the_stored_numbers(stored):
    text = report.render_block("startup", stored["startup"])
    assert _cells(_row(text, "jax backend"))[:5] == ["jax backend", "2.53 s", "2.50 s", "0.61 s", "2.40 s"]
    assert _cells(_row(text, "train.py --help"))[3] == "-"  # a script's own exit is not split off
    assert "failed: import orbax.checkpoint" in _row(text, "orbax")
