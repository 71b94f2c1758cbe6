"""Scans over seeds and hyperparameters as one ``vmap`` of the training function.

``--sweep "seed=0,1,2 actor_lr=1e-4,3e-4"`` trains the cartesian product. Keys that are
scalar hyperparameters (``config.HYPERPARAMETERS``) or ``seed`` are traced: all members with
the same static settings run as one vmapped program, compiled once. Keys that change shapes
or the program (``num_envs``, ``hidden``, ``timesteps``, ``batch_size``, ...) split the scan
into one compiled group per value, run one after the other. Keys that make no sense to scan
(output paths, logging cadence) are refused.

Writes into the output directory: ``sweep.csv`` (one row per member), ``sweep_log.csv``
(per chunk and member), ``sweep.png``, ``sweep.json``, and ``best/`` (the best member's
policy, in the format ``evaluate.py`` reads).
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

from snntd3_jax.training import runtime
from snntd3_jax.training.checkpoints import export_policy, write_config
from snntd3_jax.config import HYPERPARAMETERS, HyperParams, TrainConfig
from snntd3_jax.training.driver import EVAL_SEED_OFFSET
from snntd3_jax.training.trainer import make_train

TRACED_KEYS = frozenset(HYPERPARAMETERS) | {"seed"}
STATIC_KEYS = frozenset(
    {"num_envs", "hidden", "timesteps", "batch_size", "updates_per_iter", "policy_delay", "buffer_size",
     "warmup_steps", "actor", "reset", "success_radius", "episode_length", "total_steps"}
)


class SweepError(ValueError):
    """A sweep that cannot run (bad spec, or too large for the device); one line."""


def parse_sweep(spec: str) -> dict[str, list]:
    """``"KEY=V1,V2 KEY2=V3"`` -> {key: [typed values]}; keys may use dashes or underscores."""
    types = {f.name: f.type for f in dataclasses.fields(TrainConfig)}
    cast = {"int": int, "float": float, "str": str}
    sweep: dict[str, list] = {}
    for item in spec.split():
        if "=" not in item:
            raise SweepError(f"sweep item {item!r} is not KEY=V1,V2,...")
        key, values = item.split("=", 1)
        key = key.replace("-", "_")
        if key not in types:
            raise SweepError(f"unknown sweep key {key!r}")
        if key not in TRACED_KEYS | STATIC_KEYS:
            raise SweepError(f"{key!r} cannot be swept")
        if key in sweep:
            raise SweepError(f"sweep key {key!r} given twice")
        try:
            parsed = [cast[types[key]](v) for v in values.split(",") if v != ""]
        except ValueError:
            raise SweepError(f"bad value in {item!r}: {key} takes {types[key]} values") from None
        if not parsed:
            raise SweepError(f"sweep key {key!r} has no values")
        sweep[key] = parsed
    if not sweep:
        raise SweepError("empty sweep")
    return sweep


def members(base: TrainConfig, sweep: dict[str, list]) -> list[TrainConfig]:
    """The cartesian product as validated configs, in a fixed order."""
    keys = list(sweep)
    out = []
    for values in itertools.product(*(sweep[k] for k in keys)):
        try:
            out.append(dataclasses.replace(base, **dict(zip(keys, values))))
        except ValueError as err:
            raise SweepError(f"sweep member {dict(zip(keys, values))}: {err}") from None
    return out


def stack_hyperparams(configs: list[TrainConfig]) -> HyperParams:
    return HyperParams(**{n: jnp.asarray([getattr(c, n) for c in configs], jnp.float32) for n in HYPERPARAMETERS})


def _static_part(config: TrainConfig) -> TrainConfig:
    """The config with every traced field reset, so that members that share a program compare equal."""
    defaults = TrainConfig()
    return dataclasses.replace(config, **{k: getattr(defaults, k) for k in TRACED_KEYS})


class SweepGroup:
    """Members that share one compiled program, trained as one vmapped run."""

    def __init__(self, configs: list[TrainConfig]):
        self.configs = configs
        self.config = configs[0]
        self.trainer = make_train(self.config)
        self.hp = stack_hyperparams(configs)
        self.keys = jnp.stack([jax.random.PRNGKey(c.seed) for c in configs])
        self.eval_keys = jnp.stack([jax.random.PRNGKey(c.seed + EVAL_SEED_OFFSET) for c in configs])
        self.compile_s = 0.0
        self.memory_bytes = None

    def compile(self) -> None:
        """AOT-compiles the vmapped pieces and reads the memory they need from XLA."""
        tr, start = self.trainer, time.perf_counter()
        init = jax.jit(jax.vmap(tr.init))
        state = jax.eval_shape(init, self.keys, self.hp)
        self.init = init.lower(self.keys, self.hp).compile()
        self.chunk = jax.jit(jax.vmap(tr.chunk), donate_argnums=0).lower(state, self.hp).compile()
        self.evaluate = (
            jax.jit(jax.vmap(tr.evaluate))
            .lower(state.learner.actor_params, self.eval_keys, self.hp)
            .compile()
        )
        self.compile_s = time.perf_counter() - start
        state_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state))
        temps = []
        for fn in (self.chunk, self.evaluate):
            analysis = fn.memory_analysis()
            temps.append(getattr(analysis, "temp_size_in_bytes", 0) if analysis is not None else 0)
        self.memory_bytes = int(state_bytes + max(temps))

    def memory_per_member(self) -> int:
        """Device bytes one member needs: its state plus the largest temporaries, from XLA."""
        return -(-self.memory_bytes // len(self.configs))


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


@dataclasses.dataclass
class SweepResult:
    rows: list[dict[str, Any]]  # one per member, as in sweep.csv
    learners: list[Any]  # each member's final LearnerState (on the host), in the rows' order


def run_sweep(base: TrainConfig, spec: str, out_dir: str | Path, echo: Callable[[str], None] = print) -> SweepResult:
    """Trains every member of the sweep; returns the rows written to sweep.csv and the final learners."""
    sweep = parse_sweep(spec)
    configs = members(base, sweep)
    runtime.set_triton_gemm(base.triton_gemm)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_config(out_dir, base)
    groups: dict[TrainConfig, list[TrainConfig]] = {}
    for config in configs:
        groups.setdefault(_static_part(config), []).append(config)
    runs = [SweepGroup(group) for group in groups.values()]

    available = device_memory_bytes()
    for group in runs:
        group.compile()
        per_member = group.memory_per_member()
        need = per_member * len(group.configs)
        echo(f"group of {len(group.configs)} members: compiled in {group.compile_s:.1f}s, "
             f"{per_member / 2**20:.1f} MiB per member, {need / 2**20:.1f} MiB in all")
        if available is not None and need > 0.9 * available:
            raise SweepError(
                f"sweep needs {need / 2**30:.2f} GiB ({len(group.configs)} members x {per_member / 2**20:.1f} MiB) "
                f"but the device has {available / 2**30:.2f} GiB; use fewer members, envs or a smaller buffer"
            )

    rows: list[dict[str, Any]] = []
    learners: list[Any] = []
    log_path = out_dir / "sweep_log.csv"
    with open(log_path, "w", newline="") as log_file:
        log = csv.writer(log_file)
        log.writerow(["group", "member", "chunk", "env_steps", "train_s", "episode_return", "reached_rate", "held_rate",
                      "eval_reached_rate", "eval_held_rate", "eval_final_distance_mm"])
        best = None
        for g, group in enumerate(runs):
            start = time.perf_counter()
            state = jax.block_until_ready(group.init(group.keys, group.hp))
            returns = np.zeros(len(group.configs))
            train_s, eval_s, cfg = 0.0, 0.0, group.config
            for chunk in range(1, cfg.total_chunks + 1):
                tick = time.perf_counter()
                state, metrics = group.chunk(state, group.hp)
                metrics = jax.device_get(metrics)
                train_s += time.perf_counter() - tick
                if not np.all(metrics.finite):
                    bad = [i for i, ok in enumerate(metrics.finite) if not ok]
                    echo(f"group {g}: members {bad} became non-finite in chunk {chunk}; they are reported as failed")
                returns = np.where(metrics.episodes > 0, metrics.episode_return, returns)
                out_of_time = bool(cfg.time_budget_s) and train_s >= cfg.time_budget_s
                last = chunk == cfg.total_chunks or out_of_time
                evaluated = (cfg.eval_every and chunk % cfg.eval_every == 0) or last
                if evaluated:
                    tick = time.perf_counter()
                    keys = jax.vmap(jax.random.fold_in, (0, None))(group.eval_keys, chunk)
                    evals = jax.device_get(group.evaluate(state.learner.actor_params, keys, group.hp))
                    eval_s += time.perf_counter() - tick
                for i in range(len(group.configs)):
                    e = jax.tree.map(lambda x: x[i], evals).summary() if evaluated else {}
                    log.writerow([g, i, chunk, int(metrics.env_steps[i]), round(train_s, 2), float(metrics.episode_return[i]),
                                  float(metrics.reached_rate[i]), float(metrics.held_rate[i]),
                                  e.get("reached_rate", ""), e.get("held_rate", ""), e.get("final_distance_mm_median", "")])
                log_file.flush()
                line = f"group {g} chunk {chunk}/{cfg.total_chunks} ({train_s:.0f}s): train held " + " ".join(f"{h:.2f}" for h in metrics.held_rate)
                if evaluated:
                    line += " | eval held " + " ".join(f"{h:.2f}" for h in np.mean(evals.held, axis=-1))
                echo(line)
                if out_of_time:
                    echo(f"group {g}: time budget of {cfg.time_budget_s:.0f}s reached")
                    break
            group_wall = time.perf_counter() - start  # init, chunks and evaluations; compile is apart
            host_learners = jax.device_get(state.learner)
            for i, config in enumerate(group.configs):
                learners.append(jax.tree.map(lambda x: x[i], host_learners))
                member_eval = jax.tree.map(lambda x: x[i], evals).summary()
                row = {k: getattr(config, k) for k in sweep}
                row.update(
                    group=g, member=i, reached_rate=member_eval["reached_rate"], held_rate=member_eval["held_rate"],
                    final_distance_mm_median=member_eval["final_distance_mm_median"], final_return=float(returns[i]),
                    finite=bool(metrics.finite[i]), wall_clock_s=round(group_wall, 2), train_s=round(train_s, 2),
                    eval_s=round(eval_s, 2),
                    compile_s=round(group.compile_s, 2),
                )
                rows.append(row)
                score = (bool(metrics.finite[i]), min(row["reached_rate"], row["held_rate"]), -row["final_distance_mm_median"])
                if best is None or score > best[0]:
                    best = (score, config, jax.device_get(jax.tree.map(lambda x: x[i], state.learner.actor_params)), row)

    fields = list(sweep) + ["reached_rate", "held_rate", "final_distance_mm_median", "final_return", "finite",
                            "wall_clock_s", "train_s", "eval_s", "compile_s", "group", "member"]
    with open(out_dir / "sweep.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    table = summary_table(rows, [k for k in sweep if k != "seed"])
    echo(table)
    _, best_config, best_params, best_row = best
    export_policy(out_dir / "best", best_config, best_params, info={"sweep_row": best_row})
    (out_dir / "sweep.json").write_text(json.dumps({"sweep": sweep, "rows": rows, "best": best_row}, indent=2) + "\n")
    _plot(rows, sweep, out_dir / "sweep.png")
    echo(f"best member {best_row}: policy in {out_dir / 'best'}")
    return SweepResult(rows=rows, learners=learners)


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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config_keys = [k for k in sweep if k != "seed"]
    labels = [", ".join(f"{k}={r[k]}" for k in config_keys) or f"seed={r.get('seed')}" for r in rows]
    fig, ax = plt.subplots(figsize=(max(5, 0.5 * len(rows)), 4))
    x = np.arange(len(rows))
    ax.bar(x - 0.2, [r["reached_rate"] for r in rows], 0.4, label="reached")
    ax.bar(x + 0.2, [r["held_rate"] for r in rows], 0.4, label="held")
    ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
    ax.axhline(0.95, color="grey", lw=0.8)
    ax.set(ylabel="success rate (fresh targets)", ylim=(0, 1.02))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
