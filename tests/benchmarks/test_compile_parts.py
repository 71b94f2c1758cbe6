"""benchmarks/compile_parts.py: the pieces of a training iteration, each lowered and compiled alone."""

import jax
import jax.numpy as jnp
import pytest

from benchmarks import compile_parts

TINY = {"num_envs": 4, "batch_size": 16, "buffer_size": 256, "iters_per_chunk": 2, "eval_episodes": 4, "hidden": 16,
        "episode_length": 20}


def test_count_ops_counts_each_operation_once_nested_bodies_included():
    one = compile_parts.count_ops(jax.jit(jnp.sin).lower(1.0).as_text())
    two = compile_parts.count_ops(jax.jit(lambda x: jnp.cos(jnp.sin(x))).lower(1.0).as_text())
    looped = compile_parts.count_ops(jax.jit(lambda x: jax.lax.fori_loop(0, 3, lambda i, y: jnp.cos(jnp.sin(y)), x))
                                     .lower(1.0).as_text())
    assert two == one + 1
    assert looped > two  # the loop's body is counted, and the loop's own bookkeeping


def test_a_part_that_gives_no_result_is_a_row_with_its_reason():
    row = compile_parts.run_part("actor", TINY, timeout_s=0.01)
    assert row == {"part": "actor", "error": "no result in 0 s"}
    assert "no result" in compile_parts.render_markdown({"rows": [row]})


def test_unknown_parts_are_refused(capsys):
    with pytest.raises(SystemExit):
        compile_parts.main(["--part", "physics"])
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.slow
def test_the_iteration_holds_the_env_step_and_the_updates():
    from snntd3_jax.config import TrainConfig
    from snntd3_jax.training.trainer import make_train

    config = TrainConfig.of(**TINY)
    trainer, hp, key = make_train(config), config.hyperparams(), jax.random.PRNGKey(0)
    state, ops = jax.eval_shape(trainer.init, key, hp), {}
    for part in ("env_step", "update", "iteration"):
        fn, args = compile_parts.part_function(trainer, part, key, hp, state)
        ops[part] = compile_parts.count_ops(jax.jit(fn).lower(*args).as_text())
    assert ops["iteration"] >= ops["env_step"] + ops["update"]
    assert ops["env_step"] > ops["update"]  # at these sizes the physics is most of what XLA compiles


def test_kernels_are_counted_in_the_optimised_program():
    text = jax.jit(lambda x: jnp.sin(x).max() + jnp.cos(x).sum()).lower(jnp.ones((64, 64))).compile().as_text()
    counts = compile_parts.count_kernels(text)
    assert counts["fusions"] >= 2 and counts["custom_calls"] == 0
    assert compile_parts.count_kernels("%x = f32[] custom-call(%a), custom_call_target=\"gemm\"")["custom_calls"] == 1
