"""The headline figures: what each results file gives the summary of benchmarks/RESULTS.md.

``MEASURES`` lists the summary's rows in order, each with its target. A stage's headline
function turns one results file into ``Headline``s, each for one measure and with a rank
(smaller is better); several files may measure the same thing (the env step at 256 envs
before and after a change, a scan in float32 and in TF32), and the summary shows, per
measure, the headline with the smallest rank, so that every row is the best figure that a
committed file holds, with that file's card and date.
"""

from __future__ import annotations

import dataclasses
import statistics

from benchmarks._tables import mega, si3
from benchmarks.cli_runs import run_label, san_median

INF = float("inf")


@dataclasses.dataclass(frozen=True)
class Measure:
    """A row of the summary: its label, its target and the page that explains it."""

    label: str
    target: str
    page: str


MEASURES: dict[str, Measure] = {
    "env_256": Measure("MJX env steps/s, 256 envs", ">= 1M", "env"),
    "env_65536": Measure("MJX env steps/s, 65,536 envs; against classic MuJoCo on all cores", ">= 30M; >= 10x (16 cores)",
                         "env"),
    "train_step": Measure("train step, SAN, 256 envs", "-", "throughput"),
    "compile": Measure("train.py's compile of its defaults as of the date shown, cold / warm cache",
                       "<= 60 s / <= 10 s", "compile"),
    "to_095": Measure("wall-clock to 0.95 reached and held, SAN, defaults as of the date shown, compile included",
                      "<= 3 min (bar 10 min)", "success"),
    "recipe_cold": Measure("train.py to 0.95, start to exit, cold cache, median of a recipe's seeds", "<= 20 s, 3 seeds",
                           "recipe"),
    "recipe_warm": Measure("train.py to 0.95, start to exit, warm cache, median of a recipe's seeds", "<= 10 s, 3 seeds",
                           "recipe"),
    "peers": Measure("time to 0.95, SAN / the fastest Brax peer, one call", ">= 5x sooner", "peers"),
    "sb3": Measure("SB3 TD3 on classic MuJoCo: time to 0.95", "ours >= 50x faster", "baseline"),
    "exec": Measure("SAN per action, numpy, batch 1, median", "<= 0.05 ms (CPU)", "exec"),
    "scan": Measure("scan of N members: time / time(1 member)", "<= 2.0", "scan"),
    "broad": Measure("BROAD orientation error, ours, mean of trials", "<= 2.5 deg", "broad"),
    "imu": Measure("IMU replay (synthetic stream): success at 5 mm", "-", "imu"),
    "live": Measure("live IMU over LSL (2-core CPU): latency median / p99; real-time factor", "<= 1 ms / <= 5 ms; 1.00 +- 0.01",
                    "imu"),
    "sim2sim": Measure("sim to sim, identical episodes: held on MJX / classic MuJoCo, same held outcome", "-", "sim2sim"),
    "energy": Measure("energy proxy per action, SAN / same-size MLP", "-", "energy"),
    "posture": Measure("targets beyond the elbow-up pose's reach held, from that pose / from rest", "-", "posture"),
}


@dataclasses.dataclass(frozen=True)
class Headline:
    """One figure of one results file for the summary."""

    measure: str  # a key of MEASURES
    value: str  # the figure as the summary shows it
    rank: float  # smaller is better; the summary keeps each measure's smallest
    met: bool | None = None  # the measure's target met (None: no target, or no verdict)


def _row(data: dict, **match) -> dict | None:
    return next((r for r in data["rows"] if all(r.get(k) == v for k, v in match.items())), None)


# -- one function per stage that has headlines ---------------------------------------------
def env(data: dict) -> list[Headline]:
    """The env step at 256 and at 65,536 envs (the latter against classic MuJoCo on the host's threads)."""
    out = []
    small, large = (next((r for r in data["mjx"] if r["num_envs"] == n), None) for n in (256, 65536))
    if small:
        out.append(Headline("env_256", mega(small["steps_per_s"]), -small["steps_per_s"], small["steps_per_s"] >= 1e6))
    if large:
        steps, classic = large["steps_per_s"], (data.get("classic") or {}).get("steps_per_s")
        value, met = mega(steps), steps >= 3e7
        if classic and classic == classic:  # not NaN
            value += f", {steps / classic:.1f}x classic MuJoCo on {data['classic'].get('threads')} threads"
            met = met and steps / classic >= 10
        out.append(Headline("env_65536", value, -steps, met))
    return out


def env_linalg(data: dict) -> list[Headline]:
    """The 256-env step with the unrolled Cholesky (the env's default) against the library's."""
    unrolled, library = (_row(data, variant=f"linalg={v}", num_envs=256) for v in ("unrolled", "library"))
    if not unrolled:
        return []
    steps = unrolled["steps_per_s"]
    gain = f"; {steps / library['steps_per_s']:.2f}x the library Cholesky's {mega(library['steps_per_s'])}" if library else ""
    return [Headline("env_256", f"{mega(steps)} (unrolled Cholesky, the default{gain})", -steps, steps >= 1e6)]


def throughput(data: dict) -> list[Headline]:
    r = _row(data, actor="snn", num_envs=256)
    if not r:
        return []
    return [Headline("train_step", f"{si3(r['env_steps_per_s'])} env steps/s, {r['updates_per_s']:,.0f} updates/s",
                     -r["env_steps_per_s"])]


def _success_compile(data: dict) -> list[Headline]:
    cold = [r["compile_s"] for r in data["runs"] if r.get("cache") == "cold" and r["actor"] == "snn"]
    warm = [r["compile_s"] for r in data["runs"] if r.get("cache") == "warm" and r["actor"] == "snn"]
    if not cold and not warm:
        return []
    cold_text = f"{min(cold):.1f} s" if cold else "-"
    warm_text = "-" if not warm else (f"{min(warm):.1f}-{max(warm):.1f} s" if len(warm) > 1 else f"{warm[0]:.1f} s")
    met = (not cold or min(cold) <= 60) and (not warm or max(warm) <= 10)
    return [Headline("compile", f"{cold_text} / {warm_text}", min(cold) if cold else INF, met)]


def success(data: dict) -> list[Headline]:
    """Wall-clock to 0.95 (the median over SAN seeds, or each seed alone) and train.py's compile."""
    walls, median = san_median(data)
    if len(walls) > 1:
        text = "not reached" if median == INF else f"{median:.1f} s"
        reached = sum(w != INF for w in walls)
        out = [Headline("to_095", f"{text}, median of {len(walls)} seeds ({reached} of {len(walls)} reached)", median,
                        median <= 180)]
    else:
        out = [Headline("to_095", ("not reached" if r["wall_s"] is None else f"{r['wall_s']:.1f} s") + f", {run_label(r)}",
                        INF if r["wall_s"] is None else r["wall_s"], r["wall_s"] is not None and r["wall_s"] <= 180)
               for r in data["runs"] if r["actor"] == "snn"]
    return out + _success_compile(data)


def recipe(data: dict) -> list[Headline]:
    """Per candidate, the median start-to-exit wall-clock of its cold runs, then of its warm ones."""
    out = []
    kinds = (("recipe_cold", lambda cache: cache == "cold", 20), ("recipe_warm", lambda cache: cache.startswith("warm"), 10))
    for name in dict.fromkeys(r["candidate"] for r in data["rows"]):
        for measure, selects, target in kinds:
            walls = [r["process_wall_s"] if r.get("reached_095") else INF for r in data["rows"]
                     if r["candidate"] == name and selects(r.get("cache", "cold"))]
            if not walls:
                continue
            median = statistics.median(walls)
            reached = sum(w != INF for w in walls)
            value = ("not reached" if median == INF else f"{median:.0f} s") + f", `{name}` ({reached} of {len(walls)} seeds reached)"
            confirmed = reached == len(walls) >= 3  # the measure is a median of 3 seeds: fewer rank after
            out.append(Headline(measure, value, median if confirmed else median + 1e6, median <= target and confirmed))
    return out


def peers(data) -> list[Headline]:
    """Per call, our SAN's time to 0.95 against the fastest Brax contender's.

    A call in which no peer reached 0.95 gives a lower bound (its budget over our time); it meets
    the target, and ranks with the calls where a peer finished, only if every Brax peer raced in it,
    since the target is against the best peer."""
    from benchmarks.peers import BRAX, LABELS

    out = []
    for call in data if isinstance(data, list) else [data]:
        runs = [r for r in call["runs"] if "error" not in r]
        ours = next((r for r in runs if r["name"] == "snn"), None)
        rivals = [r for r in runs if r["name"].startswith("brax")]
        if not ours or not rivals:
            continue
        done = [r for r in rivals if r.get("success")]
        best = min(done, key=lambda r: r["success"]["wall_s"]) if done else None
        mine = ours["success"]["wall_s"] if ours.get("success") else None
        if mine is not None and best is not None:
            label, theirs = LABELS.get(best["name"], best["name"]), best["success"]["wall_s"]
            value = f"{mine:.0f} s / {theirs:.0f} s ({label}): " + (
                f"ours {theirs / mine:.2f}x sooner" if mine <= theirs else f"{label} {mine / theirs:.2f}x sooner")
            out.append(Headline("peers", value, -theirs / mine, theirs >= 5 * mine))
            continue
        names = " and ".join(LABELS.get(r["name"], r["name"]) for r in rivals)
        every_peer = set(BRAX) <= {r["name"] for r in rivals}
        if mine is None:
            theirs = f"{best['success']['wall_s']:.0f} s ({LABELS.get(best['name'], best['name'])})" if best else (
                f"{names} not in {call['budget_s']:.0f} s")
            out.append(Headline("peers", f"not reached / {theirs}", INF))
            continue
        sooner = call["budget_s"] / mine  # at least this much sooner
        value = f"{mine:.0f} s / {names} not in {call['budget_s']:.0f} s: ours >= {sooner:.1f}x sooner" + (
            "" if every_peer else " (not every peer raced)")
        out.append(Headline("peers", value, -sooner if every_peer else 1e6 - sooner, every_peer and sooner >= 5))
    return out


def baseline(data: dict) -> list[Headline]:
    t, f = data["training"], data["final_eval"]
    hit = data.get("time_to_0.95")
    if hit is None:
        return [Headline("sb3", f"not reached in {t['budget_s']:.0f} s (reached {f['reached_rate']:.3f} at the end)", INF)]
    return [Headline("sb3", f"{hit['train_time_s']:.0f} s", hit["train_time_s"])]


def exec_time(data: dict) -> list[Headline]:
    r = next((r for r in data["rows"] if r["implementation"].startswith("numpy")), None)
    return [Headline("exec", f"{r['median_ms']:.3f} ms", r["median_ms"], r["median_ms"] <= 0.05)] if r else []


def scan(data: dict) -> list[Headline]:
    """time(N) / time(1) for each N > 1 of one scan; ranked by the largest of them per member."""
    precision = (data.get("config") or {}).get("network_precision", "highest")
    one = next((r["chunk_s"] for r in data["rows"] if r["members"] == 1), None)
    ratios = {r["members"]: r.get("time_vs_one_member", r["chunk_s"] / one if one else float("nan"))
              for r in data["rows"] if r["members"] > 1}
    if not ratios:
        return []
    value = ", ".join(f"{x:.2f} at {m}" for m, x in ratios.items()) + f"; matmuls `{precision}`"
    return [Headline("scan", value, max(x / m for m, x in ratios.items()), all(x <= 2.0 for x in ratios.values()))]


def energy(data: dict) -> list[Headline]:
    ratio = data["energy_ratio_snn_to_mlp"]
    return [Headline("energy", f"{ratio:.2f}", ratio)]


def imu(data: dict) -> list[Headline]:
    return [Headline("imu", f"{data['success_rate']:.2f} over {data['trials']} holds", -data["success_rate"])]


def live_latency(data: dict) -> list[Headline]:
    live, ok = data["live"], data["checks"]
    value = f"{live['latency_ms_p50']:.2f} / {live['latency_ms_p99']:.2f} ms; {live['real_time_factor']:.4f}"
    met = ok["latency_p50"] and ok["latency_p99"] and ok["real_time_factor"] and ok.get("whole_stream", True)
    return [Headline("live", value, live["latency_ms_p50"], met)]


def sim2sim(data: dict) -> list[Headline]:
    m, c, a = data["mjx"], data["classic"], data["agreement"]
    return [Headline("sim2sim", f"{m['held_rate']:.3f} / {c['held_rate']:.3f}, same in {a['held_same_rate']:.3f} "
                                f"of {data['episodes']:,}", -a["held_same_rate"])]


def posture(data: dict) -> list[Headline]:
    """The first policy, over the elevations its elbow-up pose cannot reach: held from that pose and from rest."""
    radius_mm = 1e3 * data["success_radius_m"]
    high = {q["elevation_deg"] for q in data["poses"] if q["elbow_up_start_mm"] > radius_mm}
    first = data["rows"][0]["policy"] if data["rows"] else None
    rows = [r for r in data["rows"] if r["policy"] == first and r["elevation_deg"] in high]
    if not rows:
        return []
    held = {start: (sum(r["held"] for r in rows if r["start"] == start),
                    sum(r["episodes"] for r in rows if r["start"] == start)) for start in ("elbow_up", "rest")}
    span = f"{min(high):g}-{max(high):g} deg" if len(high) > 1 else f"{min(high):g} deg"
    (up, up_n), (rest, rest_n) = held["elbow_up"], held["rest"]
    return [Headline("posture", f"{up}/{up_n} / {rest}/{rest_n} at {span} (`{first}`)", -up / max(up_n, 1))]


def broad(data: dict) -> list[Headline]:
    means = data["decimations"].get("point", next(iter(data["decimations"].values())))["mean"]
    ref = f" (VQF {means['vqf']:.2f})" if "vqf" in means else ""
    return [Headline("broad", f"{means['kalman']:.2f} deg{ref}", means["kalman"], means["kalman"] <= 2.5)]


# -- the summary ----------------------------------------------------------------------------
def best(found: list[tuple[Headline, dict]]) -> dict[str, tuple[Headline, dict]]:
    """Per measure (in MEASURES' order), the headline of smallest rank and its file's meta; the newer file on a tie."""
    chosen: dict[str, tuple[Headline, dict]] = {}
    for head, meta in found:
        if head.measure not in MEASURES:
            raise ValueError(f"headline of an unknown measure {head.measure!r}")
        held = chosen.get(head.measure)
        if held is None or _order(head, meta) < _order(*held):
            chosen[head.measure] = (head, meta)
    return {m: chosen[m] for m in MEASURES if m in chosen}


def _order(head: Headline, meta: dict) -> tuple[float, int]:
    """Smaller rank first, then the newer date (ISO dates, YYYY-MM-DD)."""
    date = str(meta.get("date", "")).replace("-", "")
    return head.rank, -(int(date) if date.isdigit() else 0)
