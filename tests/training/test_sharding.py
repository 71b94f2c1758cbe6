"""Multi-device training: a run on 4 (forced CPU) devices equals the single-device run.

The 4-device checks run tests/_sharded_run.py in a subprocess, since the device count is an
XLA flag read once when JAX starts.
"""

import json
import os
import subprocess
import sys

import jax
import pytest

from snntd3_jax.training import sharding
from tests.helpers import ROOT


pytestmark = pytest.mark.slow  # one subprocess compiles six placements of the MJX programs


@pytest.fixture(scope="module")
def four_devices():
    # Backend optimisation off: the CPU compile of the five MJX programs is the whole cost of
    # this test, and both sides of every comparison are compiled the same way.
    flags = "--xla_force_host_platform_device_count=4 --xla_backend_optimization_level=0"
    done = subprocess.run(
        [sys.executable, "-m", "tests.training._sharded_run"], env={**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"},
        cwd=ROOT,
        capture_output=True, text=True, timeout=900, check=False,
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stdout[-2000:] + done.stderr[-4000:]
    return json.loads(lines[-1][len("RESULT "):])


@pytest.mark.parametrize("placement", sharding.BUFFER_PLACEMENTS)
def test_four_devices_give_the_single_device_parameters(four_devices, placement):
    run = four_devices[placement]
    assert four_devices["devices"] == 4
    assert four_devices["learned"], "the two chunks must include gradient updates, or equality proves little"
    assert run["params_allclose"], f"max parameter difference {run['max_param_diff']}"
    assert run["same_env_steps"]
    assert run["critic_loss"][0] == pytest.approx(run["critic_loss"][1], rel=1e-5)


@pytest.mark.parametrize("placement", sharding.BUFFER_PLACEMENTS)
def test_envs_are_split_over_the_devices(four_devices, placement):
    run = four_devices[placement]
    assert run["env_obs_spec"] == "P('data',)"
    assert run["env_state_split"], "every env_state leaf: leading axis over 'data' on 4 devices"
    assert run["learner_replicated"]
    assert run["buffer_placed"]
    assert run["buffer_obs_spec"] == ("P('data',)" if placement == "sharded" else "P()")


def test_data_parallel_updates_equal_the_single_device_run(four_devices):
    """train.py --devices: envs split and each replayed batch split, gradients all-reduced."""
    run = four_devices["data_parallel"]
    assert run["params_allclose"], f"max parameter difference {run['max_param_diff']}"
    assert run["env_state_split"] and run["learner_replicated"]
    assert run["hlo_all_reduces"] > four_devices["replicated"]["hlo_all_reduces"], "the split batch adds gradient all-reduces"


def test_sweep_members_one_per_device_equal_the_vmapped_run(four_devices):
    run = four_devices["sweep_members"]
    assert run["split"], "every leaf's member axis over 'data' on 4 devices"
    assert run["members_differ"], "the members must train differently, or equality proves little"
    assert run["params_allclose"], f"max parameter difference {run['max_param_diff']}"


def test_indivisible_num_envs_is_refused(four_devices):
    message = four_devices["indivisible_error"]
    assert message is not None and "num_envs (6)" in message and "(4)" in message


def test_make_mesh_refuses_more_devices_than_exist():
    available = len(jax.devices())
    assert sharding.make_mesh().devices.size == available
    assert sharding.make_mesh(1).axis_names == (sharding.DATA_AXIS,)
    with pytest.raises(ValueError, match=f"only {available}"):
        sharding.make_mesh(available + 1)
    with pytest.raises(ValueError):
        sharding.make_mesh(0)


def test_initialize_distributed(monkeypatch):
    for name in list(os.environ):
        if name.startswith(("JAX_COORDINATOR", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID", "SLURM_", "OMPI_")):
            monkeypatch.delenv(name)
    assert sharding.initialize_distributed() is False  # one process: nothing to start
    monkeypatch.setenv("JAX_COORDINATOR_ADDRESS", "10.0.0.1:1234")
    with pytest.raises(ValueError, match="JAX_NUM_PROCESSES and JAX_PROCESS_ID"):
        sharding.initialize_distributed()
