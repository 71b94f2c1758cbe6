"""One loader and one policy function for every consumer of a trained actor.

``load_policy(path)`` accepts a policy directory (``policy.json`` + ``actor/``), a run
directory (``config.json`` + ``checkpoints/``; the latest checkpoint's actor) or one step of
it, and returns a ``Policy``: the deterministic actor as a jitted JAX function and as a plain
numpy forward pass of the same weights. Every file is checked against its checksums before it
is read (snntd3_jax.checksums), so a damaged copy is refused in one line instead of evaluated.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from snntd3_jax import checksums
from snntd3_jax.checkpoints import ACTOR_ITEMS, RunCheckpoints, read_config
from snntd3_jax.config import TrainConfig
from snntd3_jax.files import CheckpointError, note
from snntd3_jax.learner import normalization
from snntd3_jax.learner.encoding import two_neuron_encode
from snntd3_jax.learner.networks import make_actor
from snntd3_jax.learner.spiking import NeuronParams
from snntd3_jax.policy.files import (check_finite, check_policy_files, interrupted_swap, read_policy_meta,
                                     restore_policy_params)


@dataclasses.dataclass
class Policy:
    config: TrainConfig
    params: Any  # flax parameters of the actor
    source: str  # where it was loaded from
    info: dict
    verified: bool = False  # its files matched their checksums (False: written before checksums were added)

    def __post_init__(self):
        c = self.config
        self.module = make_actor(c.network.actor, c.network.hidden, c.network.timesteps, c.network.reset,
                                 c.program.network_precision, obs_norm=c.network.obs_normalization)
        self.neuron = NeuronParams(
            threshold=jnp.float32(self.config.hyper.threshold),
            surrogate_beta=jnp.float32(self.config.hyper.surrogate_beta),
            leak=jnp.float32(self.config.hyper.leak),
        )
        self._jitted = jax.jit(lambda params, obs: self.module.apply(params, obs, self.neuron))

    def apply(self, obs: jax.Array) -> jax.Array:
        """Actions (..., 3) for observations (..., 18); jitted, on the default device."""
        return self._jitted(self.params, obs)

    def __call__(self, obs) -> np.ndarray:
        """Batch-1 convenience for host loops: obs (18,) -> action (3,) as numpy."""
        return np.asarray(self._jitted(self.params, jnp.asarray(obs, jnp.float32)))

    def numpy_policy(self) -> Callable[[np.ndarray], np.ndarray]:
        """The same forward pass in plain numpy (float32): obs (..., 18) -> action (..., 3)."""
        return numpy_forward(self.config, jax.device_get(self.params))


def numpy_forward(config: TrainConfig, params) -> Callable[[np.ndarray], np.ndarray]:
    """A numpy implementation of the actor; for the SAN the same IF dynamics as ``snntd3_jax.learner.spiking``.

    Written for batch-1 latency on a CPU: float32 throughout, the layer-1 current computed
    once (it is the same at every timestep), and the leak multiplication skipped when there
    is no leak. Accepts obs (18,) or (n, 18).
    """
    p = params["params"]
    stats = params.get(normalization.COLLECTION) if hasattr(params, "get") else None
    if stats is not None:  # the running statistics the actor normalises its input with (TrainConfig.obs_normalization)
        norm_mean = np.asarray(stats["mean"], np.float32)
        norm_std = np.maximum(np.sqrt(np.asarray(stats["var"], np.float32)), np.float32(normalization.STD_FLOOR))
    w = {name: (np.asarray(p[name]["kernel"], np.float32), np.asarray(p[name]["bias"], np.float32)) for name in ("fc1", "fc2", "fc3")}
    (w1, b1), (w2, b2), (w3, b3) = w["fc1"], w["fc2"], w["fc3"]
    threshold, leak, steps = np.float32(config.hyper.threshold), np.float32(config.hyper.leak), config.network.timesteps
    subtract, leaky = config.network.reset == "subtract", config.hyper.leak != 1.0

    def encode(obs):
        obs = np.asarray(obs, np.float32)
        if stats is not None:
            obs = np.clip((obs - norm_mean) / norm_std, -normalization.CLIP, normalization.CLIP)
        return two_neuron_encode(obs)

    def if_step(membrane, current):
        membrane = leak * membrane + current if leaky else membrane + current
        spikes = membrane >= threshold
        if subtract:
            membrane = membrane - threshold * spikes
        else:
            membrane = membrane * ~spikes
        return membrane, spikes

    def snn(obs):
        current1 = encode(obs) @ w1 + b1
        membrane = np.zeros_like(current1)
        spikes1 = np.empty((steps,) + current1.shape, np.float32)
        for t in range(steps):
            membrane, spikes1[t] = if_step(membrane, current1)
        current2 = spikes1 @ w2 + b2
        membrane = np.zeros_like(current1)
        counts = np.zeros_like(current1)
        for t in range(steps):
            membrane, spikes = if_step(membrane, current2[t])
            counts += spikes
        # the integrators sum W3 s_t + b3 over the T steps: W3 (sum_t s_t) + T b3
        return np.tanh((counts @ w3 + steps * b3) / steps)

    def mlp(obs):
        x = np.maximum(encode(obs) @ w1 + b1, 0)
        x = np.maximum(x @ w2 + b2, 0)
        return np.tanh(x @ w3 + b3)

    return snn if config.network.actor == "snn" else mlp


def template_params(config: TrainConfig):
    """Parameters of the right shapes for ``config`` (a restore target)."""
    module = make_actor(config.network.actor, config.network.hidden, config.network.timesteps, config.network.reset, obs_norm=config.network.obs_normalization)
    return module.init(jax.random.PRNGKey(0), jnp.zeros((1, 18), jnp.float32), NeuronParams.default())


def load_policy(path: str | Path, echo: Callable[[str], None] = note) -> Policy:
    """Loads the actor from a policy, run or step directory; one-line ``CheckpointError`` otherwise.

    The files are checked against their checksums before they are read (``Policy.verified``);
    a policy or checkpoint written before checksums were added loads with a line through
    ``echo`` saying so. A run directory gives its newest checkpoint that checks out.
    """
    path = Path(path)
    if not path.exists() and (swapped := interrupted_swap(path.absolute())) is not None:
        echo(f"{path} is missing: a write that was cut short left {swapped.name}; loading that")
        path = swapped
    if not path.exists():
        raise CheckpointError(f"checkpoint not found: {path}")
    if not path.is_dir():
        raise CheckpointError(f"checkpoint must be a directory: {path}")
    if (path / "policy.json").exists() or checksums.lists(path, "policy.json"):  # its checksums say what is missing
        return _load_policy_dir(path, echo)
    step = None
    run_dir = path
    if not (path / "config.json").is_file() and (path.parent.parent / "config.json").is_file() and path.name.isdigit():
        run_dir, step = path.parent.parent, int(path.name)
    if (run_dir / "config.json").is_file() and (run_dir / "checkpoints").is_dir():
        return _load_run_step(run_dir, step, path, echo)
    raise CheckpointError(f"not a snntd3_jax checkpoint: {path} (no policy.json, and no config.json with checkpoints/)")


def _load_run_step(run_dir: Path, step: int | None, path: Path, echo: Callable[[str], None]) -> Policy:
    """The actor of ``step`` of a run (default: its newest that checks out), with the config that
    step was trained with (the run's config.json for steps written before it was kept)."""
    checkpoints = RunCheckpoints(run_dir, read_only=True)
    try:
        if step is None:
            step, verified, _ = checkpoints.newest_good_step(echo, items=ACTOR_ITEMS)
        elif step not in checkpoints.steps():
            raise CheckpointError(f"no checkpoint {step} in {checkpoints.directory}")
        elif not (verified := checkpoints.check_step(step, ACTOR_ITEMS)):
            echo(checkpoints.unchecked(step))
        config = checkpoints.trained_config(step) or read_config(run_dir / "config.json")
        params, meta = checkpoints.restore_actor(template_params(config), step, check=False)
    finally:
        checkpoints.close()
    check_finite(params, path)
    return Policy(config=config, params=params, source=str(path), info=meta, verified=verified)


def _load_policy_dir(path: Path, echo: Callable[[str], None]) -> Policy:
    verified = check_policy_files(path)
    if not verified:
        echo(f"{path} carries no checksums (written before they were added): its files cannot be checked for damage")
    meta = read_policy_meta(path)
    config = read_config(path / "policy.json")
    params = restore_policy_params(path, template_params(config))
    return Policy(config=config, params=params, source=str(path), info=meta.get("info", {}), verified=verified)
