"""Scans over seeds and hyperparameters as one ``vmap`` of the training programs.

``--sweep "seed=0,1,2 actor_lr=1e-4,3e-4"`` trains the cartesian product. What a key does
follows from the config section that holds it (snntd3_jax.config): fields of the traced
``hyper`` section, and the seed (whose key is a program argument), are vmapped, so all members
with the same other settings run as one program, compiled once; fields of static sections
(``env``, ``network``, ``td3``, ``program``) split the scan into one compiled group per value,
run one after the other; the host loop's other settings (``run``) are the same for all members
and cannot be swept. Each group is ``compile_programs(trainer, SweepMembers(n))`` run by the
one driver with the sweep's hooks.

Writes into the output directory: ``sweep.csv`` (one row per member), ``sweep_log.csv``
(per chunk and member), ``sweep.png``, ``sweep.json``, ``best/`` (the best member's
policy, in the format ``evaluate.py`` reads), ``members/g<group>m<member>/``, every member's
policy (its row of sweep.csv in its info), and ``members/g<group>m<member>_best/``, every
member's actor of its best evaluation (what a single run's ``policy_best/`` is; that
evaluation in its info).
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from snntd3_jax.checkpoints import write_config
from snntd3_jax.config import HOST, SECTIONS, TRACED, HyperConfig, HyperParams, TrainConfig
from snntd3_jax.files import write_text_atomic
from snntd3_jax.policy.files import export_policy
from snntd3_jax.training import runtime
from snntd3_jax.training.driver import ChunkReport, Hook, Run, run, timed
from snntd3_jax.training.hooks import eval_key, score
from snntd3_jax.training.programs import Programs, SweepMembers, compile_programs
from snntd3_jax.training.trainer import make_train

MEMBER_KEYS = ("seed",)  # host fields that are program arguments (the key), so members can differ in them
_CAST = {"int": int, "float": float, "str": str, "bool": lambda v: {"true": True, "false": False}[v.lower()]}


class SweepError(ValueError):
    """A sweep that cannot run (bad spec, or too large for the device); one line."""


def key_role(key: str) -> str:
    """How a sweep treats ``key``: ``TRACED`` (vmapped), ``STATIC`` (one group per value) or ``HOST`` (refused)."""
    if key in MEMBER_KEYS:
        return TRACED
    return SECTIONS[TrainConfig.section_of(key)].ROLE


def parse_sweep(spec: str) -> dict[str, list]:
    """``"KEY=V1,V2 KEY2=V3"`` -> {key: [typed values]}; keys may use dashes or underscores."""
    sweep: dict[str, list] = {}
    for item in spec.split():
        if "=" not in item:
            raise SweepError(f"sweep item {item!r} is not KEY=V1,V2,...")
        key, values = item.split("=", 1)
        key = key.replace("-", "_")
        try:
            role = key_role(key)
        except ValueError:
            raise SweepError(f"unknown sweep key {key!r}") from None
        if role == HOST:
            raise SweepError(f"{key!r} cannot be swept: it is a setting of the host loop, the same for every member")
        if key in sweep:
            raise SweepError(f"sweep key {key!r} given twice")
        kind = _field_type(key)
        try:
            parsed = [_CAST[kind](v) for v in values.split(",") if v != ""]
        except (ValueError, KeyError):
            raise SweepError(f"bad value in {item!r}: {key} takes {kind} values") from None
        if not parsed:
            raise SweepError(f"sweep key {key!r} has no values")
        sweep[key] = parsed
    if not sweep:
        raise SweepError("empty sweep")
    return sweep


def _field_type(key: str) -> str:
    field = SECTIONS[TrainConfig.section_of(key)].__dataclass_fields__[key]
    return field.type if isinstance(field.type, str) else field.type.__name__


def members(base: TrainConfig, sweep: dict[str, list]) -> list[TrainConfig]:
    """The cartesian product as validated configs, in a fixed order."""
    keys = list(sweep)
    out = []
    for values in itertools.product(*(sweep[k] for k in keys)):
        try:
            out.append(base.replace(**dict(zip(keys, values))))
        except ValueError as err:
            raise SweepError(f"sweep member {dict(zip(keys, values))}: {err}") from None
    return out


def stack_hyperparams(configs: list[TrainConfig]) -> HyperParams:
    """The members' traced hyperparameters, stacked along a leading member axis."""
    names = [f.name for f in dataclasses.fields(HyperConfig)]
    return HyperParams(**{n: jnp.asarray([getattr(c.hyper, n) for c in configs], jnp.float32) for n in names})


def member_keys(configs: list[TrainConfig]) -> jax.Array:
    """(members, 2) the members' run keys."""
    return jnp.stack([jax.random.PRNGKey(c.run.seed) for c in configs])


def memory_bytes(programs: Programs, keys: jax.Array, hp: HyperParams) -> int:
    """Device bytes a group needs: its state plus the largest temporaries, from XLA."""
    state = jax.eval_shape(jax.vmap(programs.trainer.init), keys, hp)
    state_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state))
    temps = []
    for fn in (programs.chunk, programs.evaluate):
        analysis = fn.memory_analysis()
        temps.append(getattr(analysis, "temp_size_in_bytes", 0) if analysis is not None else 0)
    return int(state_bytes + max(temps))


def device_memory_bytes() -> int | None:
    stats = jax.devices()[0].memory_stats() or {}
    if "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def member_summaries(metrics: Any) -> list[dict[str, Any]]:
    """Each member's ``EvalMetrics.summary()`` from metrics with a member axis (on the host)."""
    return [jax.tree.map(lambda x: x[i], metrics).summary() for i in range(len(metrics.reached))]


class MemberEvaluator(Hook):
    """Evaluates every member on schedule (each on its own fresh targets), keeping the last; the
    report's evaluation is each member's summary, computed once for the hooks after this one."""

    def __init__(self, eval_keys: jax.Array):
        self.eval_keys = eval_keys
        self.last: list[dict[str, Any]] | None = None  # the last evaluation's summaries, by member

    def after_chunk(self, run_: Run, report: ChunkReport) -> None:
        cfg = run_.config.run
        if not ((cfg.eval_every and report.chunk % cfg.eval_every == 0) or report.final):
            return
        keys = jax.vmap(jax.random.fold_in, (0, None))(self.eval_keys, report.chunk)
        with timed(run_.meta, "eval_s"):
            self.last = member_summaries(jax.device_get(run_.programs.evaluate(run_.policy_params(), keys, run_.hp)))
        report.evaluation = {"members": self.last}


class MemberBest(Hook):
    """Every member's actor of its best evaluation so far (``hooks.score``, as a single run's
    ``BestPolicy``), kept on the host: ``best[i]`` is (the evaluation, the actor) or None before
    the first. The actors are small (a few hundred kB a member), so they are fetched only for
    the members that an evaluation improved, and written with the results at the end."""

    def __init__(self, size: int):
        self.best: list[tuple[dict[str, Any], Any] | None] = [None] * size

    def after_chunk(self, run_: Run, report: ChunkReport) -> None:
        evals = (report.evaluation or {}).get("members")
        if evals is None:
            return
        records = [dict(e, chunk=report.chunk, env_steps=int(report.metrics.env_steps[i])) for i, e in enumerate(evals)]
        better = [i for i, r in enumerate(records) if self.best[i] is None or score(r) > score(self.best[i][0])]
        if better:
            actors = jax.device_get(run_.policy_params())  # every member's, one transfer
            for i in better:
                self.best[i] = (records[i], jax.tree.map(lambda x: np.array(x[i]), actors))


class MemberLog(Hook):
    """``sweep_log.csv`` rows per chunk and member, the progress line, the members' last returns and
    finiteness (a member that became non-finite is reported, the others go on)."""

    def __init__(self, log: Any, group: int, size: int):
        self.log, self.group = log, group
        self.returns = np.zeros(size)
        self.finite = np.ones(size, bool)

    def after_chunk(self, run_: Run, report: ChunkReport) -> None:
        m = report.metrics
        bad = [i for i, ok in enumerate(m.finite) if not ok and self.finite[i]]
        if bad:
            run_.echo(f"group {self.group}: members {bad} became non-finite in chunk {report.chunk}; "
                      "they are reported as failed")
        self.finite &= np.asarray(m.finite, bool)
        self.returns = np.where(m.episodes > 0, m.episode_return, self.returns)
        evals = (report.evaluation or {}).get("members")
        for i in range(len(self.returns)):
            e = evals[i] if evals is not None else {}
            self.log.writerow([self.group, i, report.chunk, int(m.env_steps[i]), round(run_.meta["train_s"], 2),
                               float(m.episode_return[i]), float(m.reached_rate[i]), float(m.held_rate[i]),
                               e.get("reached_rate", ""), e.get("held_rate", ""), e.get("final_distance_mm_median", "")])
        line = (f"group {self.group} chunk {report.chunk}/{run_.config.total_chunks} ({run_.meta['train_s']:.0f}s): "
                "train held " + " ".join(f"{h:.2f}" for h in m.held_rate))
        if evals is not None:
            line += " | eval held " + " ".join(f"{e['held_rate']:.2f}" for e in evals)
        run_.echo(line)

    def finish(self, run_: Run) -> None:
        if run_.stop_reason:
            run_.echo(f"group {self.group}: {run_.stop_reason}")


@dataclasses.dataclass
class MemberResult:
    """One member after its group's training."""

    row: dict[str, Any]  # its row of sweep.csv
    config: TrainConfig
    learner: Any  # its final LearnerState, on the host
    best: tuple[dict[str, Any], Any] | None  # its best evaluation and that evaluation's actor (MemberBest)


@dataclasses.dataclass
class SweepResult:
    rows: list[dict[str, Any]]  # one per member, as in sweep.csv
    learners: list[Any]  # each member's final LearnerState (on the host), in the rows' order
    best: list[tuple[dict[str, Any], Any] | None]  # each member's best evaluation and its actor (MemberBest)


def _compile_groups(configs: list[TrainConfig], echo) -> list[tuple[Programs, list[TrainConfig]]]:
    """The members grouped by program, each group compiled, with a check that it fits the device."""
    groups: dict[TrainConfig, list[TrainConfig]] = {}
    for config in configs:
        groups.setdefault(config.program_identity(), []).append(config)  # members differ in traced fields and seeds alone
    available, compiled = device_memory_bytes(), []
    for group in groups.values():
        keys, hp = member_keys(group), stack_hyperparams(group)
        programs = compile_programs(make_train(group[0]), SweepMembers(len(group)), key=keys, hp=hp)
        need = memory_bytes(programs, keys, hp)
        per_member = -(-need // len(group))
        echo(f"group of {len(group)} members: compiled in {programs.compile_s:.1f}s, "
             f"{per_member / 2**20:.1f} MiB per member, {need / 2**20:.1f} MiB in all")
        if available is not None and need > 0.9 * available:
            raise SweepError(
                f"sweep needs {need / 2**30:.2f} GiB ({len(group)} members x {per_member / 2**20:.1f} MiB) "
                f"but the device has {available / 2**30:.2f} GiB; use fewer members, envs or a smaller buffer"
            )
        compiled.append((programs, group))
    return compiled


def _run_group(g: int, programs: Programs, configs: list[TrainConfig], log, sweep: dict[str, list],
               echo) -> list[MemberResult]:
    """Trains one group; returns its members' results."""
    keys, hp = member_keys(configs), stack_hyperparams(configs)
    start = time.perf_counter()
    state = jax.block_until_ready(programs.init(keys, hp))
    evaluator = MemberEvaluator(jnp.stack([eval_key(c) for c in configs]))
    member_log, member_best = MemberLog(log, g, len(configs)), MemberBest(len(configs))
    done = run(programs, state, [evaluator, member_best, member_log], configs[0], hp=hp, echo=echo)
    group_wall = time.perf_counter() - start  # init, chunks and evaluations; compile is apart
    host_learners = jax.device_get(done.state.learner)
    out = []
    for i, config in enumerate(configs):
        member_eval = evaluator.last[i]
        row = {k: getattr(getattr(config, TrainConfig.section_of(k)), k) for k in sweep}
        row.update(group=g, member=i, reached_rate=member_eval["reached_rate"], held_rate=member_eval["held_rate"],
                   final_distance_mm_median=member_eval["final_distance_mm_median"],
                   final_return=float(member_log.returns[i]), finite=bool(member_log.finite[i]),
                   wall_clock_s=round(group_wall, 2), train_s=round(done.meta["train_s"], 2),
                   eval_s=round(done.meta.get("eval_s", 0.0), 2), compile_s=round(programs.compile_s, 2))
        out.append(MemberResult(row, config, jax.tree.map(lambda x: x[i], host_learners), member_best.best[i]))
    return out


def run_sweep(base: TrainConfig, spec: str, out_dir: str | Path, echo: Callable[[str], None] = print) -> SweepResult:
    """Trains every member of the sweep; returns the rows written to sweep.csv and the final learners."""
    sweep = parse_sweep(spec)
    configs = members(base, sweep)
    runtime.set_triton_gemm(base.program.triton_gemm)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_config(out_dir, base)
    groups = _compile_groups(configs, echo)
    results = []
    with open(out_dir / "sweep_log.csv", "w", newline="") as log_file:
        log = csv.writer(log_file)
        log.writerow(["group", "member", "chunk", "env_steps", "train_s", "episode_return", "reached_rate", "held_rate",
                      "eval_reached_rate", "eval_held_rate", "eval_final_distance_mm"])
        for g, (programs, group) in enumerate(groups):
            results += _run_group(g, programs, group, log, sweep, echo)
            log_file.flush()
    _write_results(out_dir, sweep, results, echo)
    return SweepResult(rows=[r.row for r in results], learners=[r.learner for r in results],
                       best=[r.best for r in results])


def _write_results(out_dir: Path, sweep: dict[str, list], results: list[MemberResult], echo) -> None:
    rows = [r.row for r in results]
    fields = list(sweep) + ["reached_rate", "held_rate", "final_distance_mm_median", "final_return", "finite",
                            "wall_clock_s", "train_s", "eval_s", "compile_s", "group", "member"]
    with open(out_dir / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    echo(summary_table(rows, [k for k in sweep if k != "seed"]))
    top = max(results, key=lambda r: (r.row["finite"], min(r.row["reached_rate"], r.row["held_rate"]),
                                      -r.row["final_distance_mm_median"]))
    best_row = top.row
    export_policy(out_dir / "best", top.config, top.learner.actor(top.config.run.eval_actor), info={"sweep_row": best_row})
    for r in results:  # every member, so that any can be scored beside the best
        export_policy(out_dir / "members" / member_name(r.row), r.config, r.learner.actor(r.config.run.eval_actor),
                      info={"sweep_row": r.row})
        if r.best is not None:
            record, actor = r.best
            export_policy(out_dir / "members" / f"{member_name(r.row)}_best", r.config, actor,
                          info={"best_eval": record, "sweep_row": r.row})
    write_text_atomic(out_dir / "sweep.json", json.dumps({"sweep": sweep, "rows": rows, "best": best_row}, indent=2) + "\n")
    _plot(rows, sweep, out_dir / "sweep.png")
    echo(f"best member {best_row}: policy in {out_dir / 'best'}")


def member_name(row: dict[str, Any]) -> str:
    """The folder of a member's policy under ``members/``: its group and index, ``g0m3``."""
    return f"g{row['group']}m{row['member']}"


def summary_table(rows: list[dict[str, Any]], config_keys: list[str]) -> str:
    """Mean and std over seeds per non-seed configuration, as a markdown table."""
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row[k] for k in config_keys), []).append(row)
    head = config_keys + ["seeds", "reached (mean +- std)", "held (mean +- std)", "final return"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for values, group in groups.items():
        reached = np.array([r["reached_rate"] for r in group])
        held = np.array([r["held_rate"] for r in group])
        ret = np.array([r["final_return"] for r in group])
        lines.append(
            "| " + " | ".join([str(v) for v in values] + [str(len(group)), f"{reached.mean():.3f} +- {reached.std():.3f}",
                                                          f"{held.mean():.3f} +- {held.std():.3f}", f"{ret.mean():.1f}"]) + " |"
        )
    return "\n".join(lines)


def _plot(rows, sweep, path: Path) -> None:
    from matplotlib.figure import Figure  # no pyplot: a figure of its own, drawn by Agg

    config_keys = [k for k in sweep if k != "seed"]
    labels = [", ".join(f"{k}={r[k]}" for k in config_keys) or f"seed={r.get('seed')}" for r in rows]
    fig = Figure(figsize=(max(5, 0.5 * len(rows)), 4))
    ax = fig.subplots()
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["reached_rate"] for r in rows], 0.4, label="reached")
    ax.bar(x + 0.2, [r["held_rate"] for r in rows], 0.4, label="held")
    ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    ax.axhline(0.95, color="grey", lw=0.8)
    ax.set(ylabel="success rate (fresh targets)", ylim=(0, 1.02))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


__all__ = ["SweepError", "SweepResult", "key_role", "member_keys", "members", "parse_sweep", "run_sweep", "stack_hyperparams", "summary_table"]
