"""The compile-time options trace the same computation: scan and unrolled loops agree."""


import jax
import jax.numpy as jnp
import numpy as np
import pytest

from snntd3_jax.learner.buffer import Transition, buffer_add, buffer_init
from snntd3_jax.config import TrainConfig
from snntd3_jax.learner.networks import SpikingActor, TwinCritic, make_actor
from snntd3_jax.learner.spiking import NeuronParams
from snntd3_jax.learner.td3 import TD3

NEURON = NeuronParams(jnp.float32(1.0), jnp.float32(100.0), jnp.float32(1.0))


def filled_buffer(n=256):
    k = jax.random.split(jax.random.PRNGKey(0), 4)
    batch = Transition(obs=jax.random.normal(k[0], (n, 18)), action=jax.random.uniform(k[1], (n, 3), minval=-1, maxval=1),
                       reward=jax.random.normal(k[2], (n,)), next_obs=jax.random.normal(k[3], (n, 18)), terminal=jnp.zeros(n))
    return buffer_add(buffer_init(n, 18, 3), batch)


@pytest.mark.parametrize("actor", ["snn", "mlp"])
def test_scanned_critic_updates_equal_the_unrolled_ones(actor):
    buffer = filled_buffer()
    hp = TrainConfig.of(actor_lr=3e-3, critic_lr=3e-3).hyperparams()
    results = {}
    for loop in ("unroll", "scan"):
        td3 = TD3(make_actor(actor, hidden=16, timesteps=2), TwinCritic(16), policy_delay=3, batch_size=32, delay_loop=loop)
        state = td3.init(jax.random.PRNGKey(1), 18, 3)
        update = jax.jit(lambda s, k: td3.update(s, buffer, k, hp, 3))  # one block: three critic updates, then the actor's
        for i in range(3):
            state, info = update(state, jax.random.PRNGKey(10 + i))
        results[loop] = (state, info)
    (a, info_a), (b, info_b) = results["unroll"], results["scan"]
    assert int(a.critic_updates) == int(b.critic_updates) == 9
    for x, y in zip(jax.tree.leaves((a.actor_params, a.critic_params, a.target_critic_params)),
                    jax.tree.leaves((b.actor_params, b.critic_params, b.target_critic_params))):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(info_a.critic_loss), float(info_b.critic_loss), rtol=1e-5)
    # the trained parameters moved: equality is not that of two untouched states
    fresh = results["unroll"][0].replace(critic_params=TD3(make_actor(actor, 16, 2), TwinCritic(16), 3, 32).init(
        jax.random.PRNGKey(1), 18, 3).critic_params)
    assert not np.allclose(jax.tree.leaves(fresh.critic_params)[0], jax.tree.leaves(a.critic_params)[0])


def test_scanned_time_loop_equals_the_unrolled_one_and_is_a_loop():
    obs = jax.random.normal(jax.random.PRNGKey(2), (16, 18))
    unrolled, scanned = SpikingActor(hidden=32, timesteps=5), SpikingActor(hidden=32, timesteps=5, time_loop="scan")
    params = jax.tree.map(lambda p: 3.0 * p, unrolled.init(jax.random.PRNGKey(3), obs, NEURON))  # spiking at a useful rate
    a, aux_a = unrolled.apply(params, obs, NEURON, return_spikes=True)
    b, aux_b = scanned.apply(params, obs, NEURON, return_spikes=True)
    np.testing.assert_array_equal(np.asarray(aux_a["spikes2"]), np.asarray(aux_b["spikes2"]))
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
    assert 0 < float(aux_a["spikes1"].mean()) < 1
    grads = [jax.grad(lambda p, m=m: jnp.sum(m.apply(p, obs, NEURON)))(params) for m in (unrolled, scanned)]
    for x, y in zip(jax.tree.leaves(grads[0]), jax.tree.leaves(grads[1])):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    text = {m.time_loop: jax.jit(lambda p, m=m: m.apply(p, obs, NEURON)).lower(params).as_text() for m in (unrolled, scanned)}
    assert "while" in text["scan"] and "while" not in text["unroll"]


def test_loop_options_are_checked():
    with pytest.raises(ValueError, match="delay_loop"):
        TrainConfig.of(delay_loop="rolled")
    with pytest.raises(ValueError, match="time_loop"):
        TrainConfig().replace(time_loop="fori")
    with pytest.raises(ValueError, match="delay_loop"):
        TD3(make_actor("mlp", 8), TwinCritic(8), 2, 8, delay_loop="while")


@pytest.mark.slow
def test_shared_env_step_gives_the_same_chunk():
    from tests.helpers import tiny_config

    from snntd3_jax.training.trainer import SharedStepEnv, make_train

    results = []
    for shared in (False, True):
        config = tiny_config(share_env_step=shared, iters_per_chunk=6)
        trainer = make_train(config)
        assert isinstance(trainer.env, SharedStepEnv) == shared
        hp = config.hyperparams()
        state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hp)
        state, metrics = jax.jit(trainer.chunk)(state, hp)
        evaluation = jax.jit(lambda p: trainer.evaluate(p, jax.random.PRNGKey(1), hp))(state.learner.actor_params)
        results.append((state, metrics, evaluation))
    (a, ma, ea), (b, mb, eb) = results
    assert trainer.env.episode_length == 20  # attributes pass through to the wrapped env
    np.testing.assert_allclose(np.asarray(a.env_state.obs), np.asarray(b.env_state.obs), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(a.buffer.data.reward), np.asarray(b.buffer.data.reward), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(float(ma.critic_loss), float(mb.critic_loss), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(ea.final_distance), np.asarray(eb.final_distance), rtol=1e-5, atol=1e-7)
    assert float(ma.critic_loss) > 0  # the learner ran in the chunk


def test_triton_gemm_off_sets_the_xla_flag_before_the_backend_starts(monkeypatch):
    import os
    import subprocess
    import sys

    from snntd3_jax.training import runtime

    code = ("import os, jax; from snntd3_jax.training import runtime; runtime.configure(triton_gemm=False, compilation_cache=False); "
            "jax.devices(); print(os.environ['XLA_FLAGS'])")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [runtime.TRITON_GEMM_OFF]
    # here the CPU backend has started without the flag: nothing for it to change, so no error
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_optimization_level=0")
    runtime.set_triton_gemm(False)
    assert os.environ["XLA_FLAGS"] == "--xla_backend_optimization_level=0"
    # a started GPU backend without the flag: too late, and said in one line
    monkeypatch.setattr(runtime.jax, "default_backend", lambda: "gpu")
    with pytest.raises(ValueError, match="before JAX starts"):
        runtime.set_triton_gemm(False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_enable_triton_gemm=true")  # the user's own choice is kept
    runtime.set_triton_gemm(False)
    assert os.environ["XLA_FLAGS"] == "--xla_gpu_enable_triton_gemm=true"
    runtime.set_triton_gemm(True)  # the default changes nothing


def test_configure_for_a_config_sets_its_precision_and_triton_gemms_as_train_py_does():
    """The benchmarks that compile train.py's programs configure the process through the same
    call: the defaults turn Triton GEMMs off, a config with them on leaves XLA's flags alone."""
    import os
    import subprocess
    import sys

    from snntd3_jax.training import runtime

    code = ("import os, jax; from snntd3_jax.config import TrainConfig; from snntd3_jax.training import runtime; "
            "runtime.configure_for(TrainConfig.of(**{OVERRIDES}).program, compilation_cache=False); jax.devices(); "
            "print(os.environ.get('XLA_FLAGS', '-'), jax.config.jax_default_matmul_precision)")
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    for overrides, flags, precision in (({}, runtime.TRITON_GEMM_OFF, "highest"),
                                        ({"triton_gemm": True, "matmul_precision": "high"}, "-", "high")):
        done = subprocess.run([sys.executable, "-c", code.replace("{OVERRIDES}", repr(overrides))], env=env,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert done.stdout.split() == [flags, precision]


@pytest.mark.slow  # compiles the programs twice (45 s on two cores)
def test_the_evaluation_compiled_in_the_background_is_the_upfront_one_and_training_does_not_wait(tmp_path):
    import threading

    from tests.helpers import tiny_config

    from snntd3_jax.training.exec_cache import ExecutableCache
    from snntd3_jax.training.programs import BackgroundProgram, OneDevice, compile_programs, forget_compiled
    from snntd3_jax.training.trainer import make_train

    forget_compiled()
    outputs, gate = {}, threading.Event()
    for mode in ("upfront", "background"):
        config = tiny_config(eval_compile=mode, seed=4)
        trainer = make_train(config)
        key, hp = jax.random.PRNGKey(4), config.hyperparams()
        if mode == "background":  # hold the evaluation's trace until the chunk has run: it must not be needed first
            real_evaluate = trainer.evaluate

            def held_evaluate(*args, **kwargs):
                assert gate.wait(120)
                return real_evaluate(*args, **kwargs)

            object.__setattr__(trainer, "evaluate", held_evaluate)
        cache = ExecutableCache(tmp_path / mode)
        programs = compile_programs(trainer, OneDevice(), key=key, hp=hp, cache=cache, echo=lambda _: None)
        assert isinstance(programs.evaluate, BackgroundProgram) == (mode == "background")
        state, _ = programs.chunk(programs.init(key, hp), hp)  # the chunk runs with the evaluation not compiled
        if mode == "background":
            assert not programs.evaluate.ready and programs.evaluate.compile_s is None
            assert cache.load(config, "evaluate") is None  # stored once it exists
            gate.set()
        outputs[mode] = programs.evaluate(state.learner.actor_params, jax.random.PRNGKey(9), hp)
        if mode == "background":
            assert programs.evaluate.compile_s > 0 and cache.load(config, "evaluate") is not None
    forget_compiled()
    for a, b in zip(jax.tree.leaves(outputs["upfront"]), jax.tree.leaves(outputs["background"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_auto_compiles_the_evaluation_upfront_on_a_cpu_and_in_the_background_elsewhere(monkeypatch):
    from snntd3_jax.training import programs

    assert jax.default_backend() == "cpu" and not programs.in_background("auto")
    assert programs.in_background("background") and not programs.in_background("upfront")
    monkeypatch.setattr(programs.jax, "default_backend", lambda: "gpu")
    assert programs.in_background("auto") and not programs.in_background("upfront")
