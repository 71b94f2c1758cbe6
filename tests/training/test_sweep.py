"""A vmapped scan equals its members run one by one."""

import csv
import json
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from tests.helpers import tiny_config
from snntd3_jax.training.hooks import EVAL_SEED_OFFSET
from snntd3_jax.policy.evaluation import EvalMetrics
from snntd3_jax.policy.loader import load_policy
from snntd3_jax.training.sweep import (MemberBest, SweepError, member_name, member_summaries, members, parse_sweep,
                                      run_sweep)
from snntd3_jax.training.trainer import make_train

SPEC = "seed=0,1 actor_lr=1e-3,3e-4"


@pytest.mark.slow  # five runs compiled (about a minute on two cores)
def test_two_by_two_scan_equals_four_single_runs(tmp_path):
    base = tiny_config(eval_every=0)
    configs = members(base, parse_sweep(SPEC))
    assert [(c.run.seed, c.hyper.actor_lr) for c in configs] == [(0, 1e-3), (0, 3e-4), (1, 1e-3), (1, 3e-4)]
    result = run_sweep(base, SPEC, tmp_path / "sweep", echo=lambda s: None)

    # the single runs share one compiled program: seeds and hyperparameters are arguments
    trainer = make_train(base)
    init, chunk, evaluate = jax.jit(trainer.init), jax.jit(trainer.chunk), jax.jit(trainer.evaluate)
    with open(tmp_path / "sweep" / "sweep.csv") as f:
        written = list(csv.DictReader(f))
    assert len(result.rows) == len(written) == 4
    for row in written:  # the wall-clock of the member's group covers its training time
        assert float(row["wall_clock_s"]) >= float(row["train_s"]) > 0
    for config, row, learner in zip(configs, result.rows, result.learners):
        hp = config.hyperparams()
        state = init(jax.random.PRNGKey(config.run.seed), hp)
        last_return = 0.0  # the sweep reports the mean return of the last chunk in which episodes ended
        for _ in range(config.total_chunks):
            state, metrics = chunk(state, hp)
            last_return = float(metrics.episode_return) if metrics.episodes > 0 else last_return
        for a, b in zip(jax.tree.leaves(state.learner), jax.tree.leaves(learner)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)
        assert row["final_return"] == pytest.approx(last_return, rel=1e-4, abs=1e-4)
        key = jax.random.fold_in(jax.random.PRNGKey(config.run.seed + EVAL_SEED_OFFSET), config.total_chunks)
        expected = evaluate(state.learner.actor_params, key, hp).summary()
        assert row["reached_rate"] == pytest.approx(expected["reached_rate"])
        assert row["final_distance_mm_median"] == pytest.approx(expected["final_distance_mm_median"], rel=1e-3)

    # the members really differ (seeds and learning rates are traced, not ignored)
    kernels = [np.asarray(m.actor_params["params"]["fc1"]["kernel"]) for m in result.learners]
    assert not np.allclose(kernels[0], kernels[1]) and not np.allclose(kernels[0], kernels[2])
    best = json.loads((tmp_path / "sweep" / "sweep.json").read_text())["best"]
    policy = load_policy(tmp_path / "sweep" / "best")
    assert policy.config.run.seed == best["seed"] and policy.config.hyper.actor_lr == pytest.approx(best["actor_lr"])
    for config, row in zip(configs, result.rows):  # every member's policy, by its group and index
        member = load_policy(tmp_path / "sweep" / "members" / member_name(row))
        assert (member.config.run.seed, member.config.hyper.actor_lr) == (config.run.seed, config.hyper.actor_lr)
    for best, row in zip(result.best, result.rows):  # and every member's best evaluation, with its actor
        record, actor = best
        written = load_policy(tmp_path / "sweep" / "members" / f"{member_name(row)}_best")
        assert json.loads((tmp_path / "sweep" / "members" / f"{member_name(row)}_best" / "policy.json").read_text())[
            "info"]["best_eval"]["chunk"] == record["chunk"]
        for a, b in zip(jax.tree.leaves(written.params), jax.tree.leaves(actor)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_sweep_spec_errors():
    with pytest.raises(SweepError, match="unknown"):
        parse_sweep("learning_rate=1,2")
    with pytest.raises(SweepError, match="cannot be swept"):
        parse_sweep("eval_every=1,2")
    with pytest.raises(SweepError, match="KEY=V1"):
        parse_sweep("seed")
    with pytest.raises(SweepError, match="bad value"):
        parse_sweep("seed=a,b")


def test_shape_keys_split_into_groups():
    configs = members(tiny_config(), parse_sweep("hidden=8,16 seed=0,1"))
    assert len({c.program_identity() for c in configs}) == 2


def _member_evals(held_per_member, episodes=4):
    """The members' summaries of EvalMetrics in which member i holds (and reaches) held_per_member[i]
    of the episodes, as the sweep's evaluator reports them."""
    flags = np.array([[e < round(h * episodes) for e in range(episodes)] for h in held_per_member])
    zeros = np.zeros(flags.shape, np.float32)
    return member_summaries(EvalMetrics(reached=flags, held=flags, final_distance=zeros + 1e-3, min_distance=zeros,
                                        episode_return=zeros, collision_steps=zeros))


def test_each_members_best_actor_is_the_one_of_its_best_evaluation():
    hook = MemberBest(2)
    # per chunk: the members' held rates and an actor whose leaf tells the chunk and the member
    held = {1: (0.25, 0.5), 2: (0.75, 0.25), 3: (0.5, 0.5), 4: (None, None)}  # chunk 4: no evaluation
    for chunk, rates in held.items():
        actors = {"w": np.array([[chunk * 10.0], [chunk * 10.0 + 1]])}  # member axis first, as in a sweep
        run_ = SimpleNamespace(policy_params=lambda a=actors: a)
        report = SimpleNamespace(chunk=chunk, metrics=SimpleNamespace(env_steps=np.array([chunk * 100] * 2)),
                                 evaluation=None if rates[0] is None else {"members": _member_evals(rates)})
        hook.after_chunk(run_, report)
    (first_eval, first_actor), (second_eval, second_actor) = hook.best
    assert (first_eval["chunk"], first_eval["held_rate"], first_eval["env_steps"]) == (2, 0.75, 200)
    assert first_actor["w"].tolist() == [20.0]  # member 0's row of chunk 2's actors
    assert (second_eval["chunk"], second_eval["held_rate"]) == (1, 0.5)  # later ties and drops do not replace it
    assert second_actor["w"].tolist() == [11.0]
