"""A Brax PPO policy trained by peers.py, written and read back without pickle.

``save_ppo_policy(path, params, settings)`` writes the arrays of PPO's ``(normalizer, policy,
value)`` parameters into one ``.npz`` file, each under its tree path, with the network's sizes
and peers.py's settings beside them as JSON (``path.json``). ``load_ppo_policy(path)`` builds
the same networks with Brax (``ppo_networks.make_ppo_networks``, observation normalisation on,
as PPO's ``normalize_observations=True`` trains them), fills them from the file (``np.load``
with ``allow_pickle=False``, so loading runs no code) and returns the deterministic policy as
a numpy function ``obs -> action`` for the classic env, as ``posture_trap.py`` runs our SAN's.

Needs the optional extra ``brax``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

FORMAT = "snntd3_jax brax ppo policy 1"


def _flat(tree) -> dict[str, Any]:
    """The leaves of ``tree`` by their tree path (``jax.tree_util.keystr``), in the tree's order."""
    import jax

    return {jax.tree_util.keystr(path): leaf for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]}


def _template(observation_size: int, action_size: int):
    """PPO's networks of the default sizes and a ``(normalizer, policy, value)`` of their shapes."""
    import jax
    import jax.numpy as jnp
    from brax.training.acme import running_statistics, specs
    from brax.training.agents.ppo import networks as ppo_networks

    networks = ppo_networks.make_ppo_networks(observation_size, action_size,
                                              preprocess_observations_fn=running_statistics.normalize)
    key = jax.random.PRNGKey(0)
    normalizer = running_statistics.init_state(specs.Array((observation_size,), jnp.dtype("float32")))
    return networks, (normalizer, networks.policy_network.init(key), networks.value_network.init(key))


def save_ppo_policy(path: Path, params, observation_size: int, action_size: int, settings: dict[str, Any]) -> None:
    """Writes ``params`` (PPO's ``(normalizer, policy, value)``) to ``path`` (.npz) and ``path.json``."""
    path = Path(path)
    _, template = _template(observation_size, action_size)
    arrays = {name: np.asarray(leaf) for name, leaf in _flat(params).items()}
    if sorted(arrays) != sorted(_flat(template)):
        raise ValueError("these parameters are not those of make_ppo_networks' default sizes")
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    meta = {"format": FORMAT, "observation_size": observation_size, "action_size": action_size, "settings": settings}
    Path(f"{path}.json").write_text(json.dumps(meta, indent=1, default=str) + "\n")


def load_ppo_policy(path: Path) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic policy of a file that ``save_ppo_policy`` wrote, as ``obs -> action`` (numpy)."""
    import jax
    import jax.numpy as jnp

    path = Path(path)
    meta_path = Path(f"{path}.json")
    if not path.is_file() or not meta_path.is_file():
        raise FileNotFoundError(f"{path}: a Brax PPO policy is a .npz file with its .npz.json beside it")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != FORMAT:
        raise ValueError(f"{meta_path}: not a Brax PPO policy of peers.py (format {meta.get('format')!r})")
    networks, template = _template(int(meta["observation_size"]), int(meta["action_size"]))
    with np.load(path, allow_pickle=False) as stored:
        arrays = {name: stored[name] for name in stored.files}
    leaves = _flat(template)
    missing = [name for name in leaves if name not in arrays]
    if missing or len(arrays) != len(leaves):
        raise ValueError(f"{path}: the arrays are not those of PPO's networks (missing {missing[:3]})")
    filled = [jnp.asarray(arrays[name], leaf.dtype) if hasattr(leaf, "dtype") else type(leaf)(arrays[name])
              for name, leaf in leaves.items()]  # a Python scalar (the normaliser's std_eps) stays one
    params = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(template), filled)
    from brax.training.agents.ppo import networks as ppo_networks

    act = jax.jit(ppo_networks.make_inference_fn(networks)(params, deterministic=True))
    key = jax.random.PRNGKey(0)  # unused by the deterministic policy
    return lambda obs: np.asarray(act(jnp.asarray(obs, jnp.float32), key)[0], np.float64)


__all__ = ["load_ppo_policy", "save_ppo_policy"]
