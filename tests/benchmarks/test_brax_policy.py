"""benchmarks/brax_policy.py: a Brax PPO policy written by peers.py reads back as the same policy, without pickle."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("brax")

from benchmarks import brax_policy, posture_trap  # noqa: E402


def random_ppo_params(observation_size=18, action_size=3, seed=1):
    """PPO's (normalizer, policy, value) with random weights and a normaliser that has seen data."""
    from brax.training.acme import running_statistics

    networks, (normalizer, policy, value) = brax_policy._template(observation_size, action_size)
    key = jax.random.PRNGKey(seed)
    policy, value = (jax.tree.map(lambda x, k=k: x + 0.3 * jax.random.normal(k, x.shape, x.dtype), tree)
                     for k, tree in zip(jax.random.split(key), (policy, value)))
    normalizer = running_statistics.update(normalizer, jax.random.normal(key, (64, observation_size)) * 2.0 + 1.0)
    return networks, (normalizer, policy, value)


def test_a_saved_policy_acts_as_the_one_trained_and_loads_no_pickle(tmp_path):
    from brax.training.agents.ppo import networks as ppo_networks

    networks, params = random_ppo_params()
    path = tmp_path / "brax_ppo.policy.npz"
    brax_policy.save_ppo_policy(path, params, 18, 3, {"learning_rate": 1e-3})
    assert json.loads((tmp_path / "brax_ppo.policy.npz.json").read_text())["settings"] == {"learning_rate": 1e-3}
    with np.load(path, allow_pickle=False) as stored:  # plain arrays only
        assert all(stored[name].dtype != object for name in stored.files)
    policy = brax_policy.load_ppo_policy(path)
    act = ppo_networks.make_inference_fn(networks)(params, deterministic=True)
    obs = np.random.default_rng(0).normal(size=(5, 18))
    for o in obs:
        want = np.asarray(act(jnp.asarray(o, jnp.float32), jax.random.PRNGKey(0))[0])
        np.testing.assert_allclose(policy(o), want, rtol=1e-6, atol=1e-6)
    assert np.abs(policy(obs[0]) - policy(obs[1])).max() > 1e-3  # it depends on the observation


def test_parameters_of_other_networks_are_refused(tmp_path):
    _, (normalizer, policy, value) = random_ppo_params()
    with pytest.raises(ValueError, match="default sizes"):
        brax_policy.save_ppo_policy(tmp_path / "p.npz", (normalizer, policy), 18, 3, {})
    brax_policy.save_ppo_policy(tmp_path / "p.npz", (normalizer, policy, value), 18, 3, {})
    meta = tmp_path / "p.npz.json"
    meta.write_text(meta.read_text().replace("brax ppo policy", "something else"))
    with pytest.raises(ValueError, match="not a Brax PPO policy"):
        brax_policy.load_ppo_policy(tmp_path / "p.npz")


def test_posture_trap_runs_a_brax_policy(tmp_path, capsys):
    _, params = random_ppo_params()
    path = tmp_path / "brax_ppo.policy.npz"
    brax_policy.save_ppo_policy(path, params, 18, 3, {})
    out = tmp_path / "posture.json"
    assert posture_trap.main(["--brax-ppo", f"ppo={path}", "--elevations", "58.5", "--azimuths", "1",
                              "--steps", "5", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [(r["policy"], r["start"], r["episodes"]) for r in rows] == [("ppo", "elbow_up", 1), ("ppo", "rest", 1)]
    assert posture_trap.main(["--brax-ppo", str(tmp_path / "missing.npz")]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("posture_trap.py: error: --brax-ppo")
