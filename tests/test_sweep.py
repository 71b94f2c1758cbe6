"""A vmapped scan equals its members run one by one."""

import csv
import json

import jax
import numpy as np
import pytest

from conftest import tiny_config
from snntd3_jax.loop import EVAL_SEED_OFFSET
from snntd3_jax.policy import load_policy
from snntd3_jax.sweep import SweepError, SweepGroup, members, parse_sweep, run_sweep
from snntd3_jax.trainer import make_train

SPEC = "seed=0,1 actor_lr=1e-3,3e-4"


def single_run(config):
    trainer = make_train(config)
    hp = config.hyperparams()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(config.seed), hp)
    chunk = jax.jit(trainer.chunk)
    history = []
    for _ in range(config.total_chunks):
        state, metrics = chunk(state, hp)
        history.append(metrics)
    return trainer, state, history


def test_two_by_two_scan_equals_four_single_runs(tmp_path):
    base = tiny_config(eval_every=0)
    configs = members(base, parse_sweep(SPEC))
    assert [(c.seed, c.actor_lr) for c in configs] == [(0, 1e-3), (0, 3e-4), (1, 1e-3), (1, 3e-4)]

    group = SweepGroup(configs)
    group.compile()
    state = group.init(group.keys, group.hp)
    scanned = []
    for _ in range(base.total_chunks):
        state, metrics = group.chunk(state, group.hp)
        scanned.append(metrics)

    for i, config in enumerate(configs):
        trainer, single, history = single_run(config)
        for a, b in zip(jax.tree.leaves(single.learner), jax.tree.leaves(jax.tree.map(lambda x: x[i], state.learner))):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
        for chunk_single, chunk_scanned in zip(history, scanned):
            np.testing.assert_allclose(float(chunk_single.critic_loss), float(chunk_scanned.critic_loss[i]), rtol=1e-4, atol=1e-6)
            assert float(chunk_single.episode_return) == pytest.approx(float(chunk_scanned.episode_return[i]), rel=1e-4, abs=1e-4)

    # the members really differ (seeds and learning rates are traced, not ignored)
    kernels = np.asarray(state.learner.actor_params["params"]["fc1"]["kernel"])
    assert not np.allclose(kernels[0], kernels[1]) and not np.allclose(kernels[0], kernels[2])

    # the CLI path: one row per member with the single runs' evaluation, the best one exported
    rows = run_sweep(base, SPEC, tmp_path / "sweep", echo=lambda s: None)
    with open(tmp_path / "sweep" / "sweep.csv") as f:
        written = list(csv.DictReader(f))
    assert len(rows) == len(written) == 4
    for row, config in zip(rows, configs):
        trainer, single, _ = single_run(config)
        key = jax.random.fold_in(jax.random.PRNGKey(config.seed + EVAL_SEED_OFFSET), config.total_chunks)
        expected = trainer.evaluate(single.learner.actor_params, key, config.hyperparams()).summary()
        assert row["reached_rate"] == pytest.approx(expected["reached_rate"])
        assert row["final_distance_mm_median"] == pytest.approx(expected["final_distance_mm_median"], rel=1e-3)
    best = json.loads((tmp_path / "sweep" / "sweep.json").read_text())["best"]
    policy = load_policy(tmp_path / "sweep" / "best")
    assert policy.config.seed == best["seed"] and policy.config.actor_lr == pytest.approx(best["actor_lr"])


def test_sweep_spec_errors():
    with pytest.raises(SweepError, match="unknown"):
        parse_sweep("learning_rate=1,2")
    with pytest.raises(SweepError, match="cannot be swept"):
        parse_sweep("eval_every=1,2")
    with pytest.raises(SweepError, match="KEY=V1"):
        parse_sweep("seed")
    with pytest.raises(SweepError, match="bad value"):
        parse_sweep("seed=a,b")


def test_shape_keys_split_into_groups(tmp_path):
    configs = members(tiny_config(), parse_sweep("hidden=8,16 seed=0,1"))
    from snntd3_jax.sweep import _static_part

    assert len({_static_part(c) for c in configs}) == 2
