"""``Reacher3D`` as a Brax environment, so that any Brax training algorithm runs on the task.

Needs the optional extra ``brax`` (``pip install -e ".[brax]"``, brax 0.14.2). Usage::

    from brax.training.agents.ppo import train as ppo
    from envs.brax import BraxReacher3D, wrap_for_training

    env = BraxReacher3D()
    make_policy, params, metrics = ppo.train(
        env, num_timesteps=..., episode_length=env.episode_length,
        wrap_env_fn=wrap_for_training, ...)

``wrap_env_fn=wrap_for_training`` is required, and ``step`` refuses Brax's default wrapping at
trace time. The reason, and what this module chose:

* Brax's ``AutoResetWrapper`` (``brax.envs.wrappers.training``) does not call ``reset`` when an
  episode ends: it copies back ``state.info['first_pipeline_state']`` and ``first_obs``, the
  state the slot started from. On this task that would replay one start pose and one target
  per env slot for the whole run (MuJoCo Playground's ``wrap_for_brax_training`` does the
  same unless ``full_reset=True``). Every episode here must draw a fresh start and target.
* ``Reacher3D.step`` already resets finished episodes itself, drawing a fresh start and
  target from the key it carries, and selects only the ``mjx.Data`` fields that the next
  physics step reads. ``BraxReacher3D.step`` is that step: after the last step of an
  episode, ``state.obs`` is the first observation of the next one, which is also what a Brax
  env under ``AutoResetWrapper`` returns.
* ``wrap_for_training`` is Brax's own stack with the auto-reset replaced: ``VmapWrapper``,
  then Brax's ``EpisodeWrapper`` (step count, ``done`` at the time limit,
  ``info['truncation']`` and the per-episode sums in ``info['episode_metrics']``), then
  ``ResetStepCount``, which only zeroes the step count of finished episodes (the one other
  thing ``AutoResetWrapper`` does). ``done`` from ``BraxReacher3D`` is the termination alone
  (a non-finite physics state), so that ``EpisodeWrapper`` marks the time limit as a
  truncation: PPO's GAE and SAC's critic loss read ``info['truncation']``. Its time limit and
  ``Reacher3D``'s are the same number (``wrap_for_training`` checks), so both count the same
  steps from the same reset.

``state.pipeline_state`` is the whole ``Reacher3D`` ``EnvState`` (its ``.data`` is the
``mjx.Data``). ``state.metrics`` carries, per step, values whose sum over an episode is the
episode's figure, since that is how Brax's ``EvalWrapper`` and ``EpisodeWrapper`` aggregate
metrics: ``reached`` and ``held`` (1 at the last step of an episode that reached, or held,
the target within the success radius; the rates of ``snntd3_jax.policy.evaluation``),
``final_distance`` (the fingertip-to-target distance in metres at the last step) and
``distance_per_step`` (the distance at every step; Brax divides ``*_per_step`` metrics by the
episode length, giving the mean distance over the episode). Brax's evaluator reports them as
``eval/episode_reached`` and so on. ``step`` updates ``state.metrics`` in place, keeping keys
that wrappers added (``EvalWrapper`` adds ``reward``).

jax >= 0.10 removed ``jax.device_put_replicated``, which brax 0.14.2's PPO and SAC call
(google/brax issue 671, fixed upstream after 0.14.2). Importing this module defines it, only
where it is missing, as a stack of copies placed one per device, which is what the removed
function returned; see ``_device_put_replicated``.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

try:
    from brax.envs.base import Env, State, Wrapper
    from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError('envs.brax needs brax: pip install -e ".[brax]"') from err

from envs.reacher3d import EnvState, Reacher3D

METRICS = ("reached", "held", "final_distance", "distance_per_step")


def _device_put_replicated(value: Any, devices) -> Any:
    """``jax.device_put_replicated`` as jax < 0.10 defined it: ``value`` stacked once per device.

    Each leaf gets a new leading axis of ``len(devices)``, and copy i lives on device i (the
    layout ``jax.pmap`` expects of a replicated argument).
    """
    devices = list(devices)
    sharding = jax.sharding.NamedSharding(jax.sharding.Mesh(np.array(devices), ("d",)), jax.sharding.PartitionSpec("d"))
    return jax.tree.map(lambda leaf: jax.device_put(jnp.stack([jnp.asarray(leaf)] * len(devices)), sharding), value)


if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = _device_put_replicated


class BraxReacher3D(Env):
    """``Reacher3D`` behind Brax's ``Env`` interface (one env; ``wrap_for_training`` batches it).

    Keyword arguments go to ``Reacher3D`` (``episode_length``, ``success_radius``, ...).
    """

    def __init__(self, env: Reacher3D | None = None, **reacher_kwargs):
        if env is not None and reacher_kwargs:
            raise ValueError("pass either a Reacher3D or its keyword arguments, not both")
        self.env = env if env is not None else Reacher3D(**reacher_kwargs)

    # -- Brax's Env interface ------------------------------------------------------------
    @property
    def observation_size(self) -> int:
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def episode_length(self) -> int:
        """Steps per episode; pass it as ``episode_length`` to Brax's ``train``."""
        return self.env.episode_length

    @property
    def dt(self) -> float:
        """Seconds per step (the control period)."""
        return float(self.env.mj_model.opt.timestep)

    def reset(self, rng: jax.Array) -> State:
        """A new episode from ``rng``: fresh random start and target (``Reacher3D.reset``)."""
        env_state = self.env.reset(rng)
        zero = jnp.zeros((), jnp.float32)
        return State(
            pipeline_state=env_state,
            obs=env_state.obs,
            reward=zero,
            done=zero,
            metrics={name: zero for name in METRICS},
            info={},
        )

    def step(self, state: State, action: jax.Array) -> State:
        """One control period; a finished episode restarts with a fresh start and target.

        ``done`` is the termination only (the time limit is ``EpisodeWrapper``'s truncation).
        """
        if "first_pipeline_state" in state.info:
            raise ValueError(
                "BraxReacher3D is wrapped by Brax's AutoResetWrapper, which would replay each env slot's first "
                "target: pass wrap_env_fn=envs.brax.wrap_for_training to Brax's train"
            )
        env_state: EnvState = self.env.step(state.pipeline_state, action)
        ended = env_state.episode_done
        last = env_state.last_episode
        state.metrics.update(
            reached=jnp.where(ended & last.reached, 1.0, 0.0).astype(jnp.float32),
            held=jnp.where(ended & last.held, 1.0, 0.0).astype(jnp.float32),
            final_distance=jnp.where(ended, last.distance, 0.0).astype(jnp.float32),
            distance_per_step=jnp.where(ended, last.distance, env_state.metrics.distance).astype(jnp.float32),
        )
        return state.replace(
            pipeline_state=env_state,
            obs=env_state.obs,
            reward=env_state.reward,
            done=env_state.done.astype(jnp.float32),
        )


class ResetStepCount(Wrapper):
    """Zeroes ``info['steps']`` of finished episodes and clears ``done`` before the next step.

    The part of Brax's ``AutoResetWrapper`` that this task still needs: the env itself has
    already started the next episode (with a fresh target) inside its step.
    """

    def step(self, state: State, action: jax.Array) -> State:
        steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]), state.info["steps"])
        state.info.update(steps=steps)
        return self.env.step(state.replace(done=jnp.zeros_like(state.done)), action)


def wrap_for_training(
    env: BraxReacher3D,
    episode_length: int | None = None,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
) -> Wrapper:
    """Brax's training wrappers for ``BraxReacher3D`` (the ``wrap_env_fn`` of Brax's ``train``).

    ``VmapWrapper``, ``EpisodeWrapper`` and ``ResetStepCount``: batched, time limit as
    ``info['truncation']``, each episode with a fresh start and target.
    """
    if not isinstance(env, BraxReacher3D):
        raise TypeError(f"wrap_for_training wraps a BraxReacher3D, got {type(env).__name__}")
    episode_length = env.episode_length if episode_length is None else int(episode_length)
    if episode_length != env.episode_length:
        raise ValueError(
            f"episode_length {episode_length} differs from the env's ({env.episode_length}): "
            f"build BraxReacher3D(episode_length={episode_length})"
        )
    if action_repeat != 1:
        raise ValueError(f"action_repeat must be 1 (the env resets at step granularity), got {action_repeat}")
    if randomization_fn is not None:
        raise ValueError("domain randomisation is not supported by BraxReacher3D")
    return ResetStepCount(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))
