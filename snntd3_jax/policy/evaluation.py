"""Deterministic evaluation of a policy on fresh random targets (the task's rates: docs/task.md).

Two rates: **reached** (fingertip within the success radius at some step of the episode) and
**held** (within it over the last 50 steps of the 500-step episode).
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import Reacher3D


@struct.dataclass
class EvalMetrics:
    """Per-episode results of an evaluation (leading axis: episode)."""

    reached: jax.Array  # (E,) bool
    held: jax.Array  # (E,) bool
    final_distance: jax.Array  # (E,) metres, at the last step
    min_distance: jax.Array  # (E,) metres
    episode_return: jax.Array  # (E,)
    collision_steps: jax.Array  # (E,) steps with a ground or self-collision flag

    def summary(self) -> dict[str, float]:
        """Rates and medians as plain floats (for JSON and logs)."""
        return {
            "episodes": int(np.asarray(self.reached).shape[0]),
            "reached_rate": float(np.mean(self.reached)),
            "held_rate": float(np.mean(self.held)),
            "final_distance_mm_median": float(np.median(self.final_distance) * 1e3),
            "final_distance_mm_p95": float(np.percentile(self.final_distance, 95) * 1e3),
            "return_mean": float(np.mean(self.episode_return)),
            "collision_steps_mean": float(np.mean(self.collision_steps)),
        }


def evaluate_mjx(env: Reacher3D, policy: Callable[[jax.Array], jax.Array], key: jax.Array, episodes: int) -> EvalMetrics:
    """Runs ``episodes`` full episodes in parallel under ``policy`` (obs (E, 18) -> action (E, 3)).

    Pure and jittable (``episodes`` and the env are static); every episode has its own
    random start and target drawn from ``key``.
    """
    state = jax.vmap(env.reset)(jax.random.split(key, episodes))

    def body(state, _):
        return jax.vmap(env.step)(state, policy(state.obs)), None

    state, _ = jax.lax.scan(body, state, None, length=env.episode_length)
    last = state.last_episode
    return EvalMetrics(
        reached=last.reached,
        held=last.held,
        final_distance=last.distance,
        min_distance=last.min_distance,
        episode_return=last.episode_return,
        collision_steps=last.ground_steps + last.self_steps,
    )


def evaluate_classic(policy: Callable[[np.ndarray], np.ndarray], seed: int, episodes: int, env=None, timer=None):
    """The same evaluation on classic MuJoCo, one episode after another (batch-1 policy calls).

    Returns (EvalMetrics, per-call seconds). ``policy`` maps obs (18,) to action (3,).
    """
    import time

    from envs import Reacher3DEnv

    env = env or Reacher3DEnv()
    fields = {name: [] for name in EvalMetrics.__dataclass_fields__}
    call_s = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        total, collisions, min_distance = 0.0, 0, np.inf
        for _ in range(env.episode_length):
            start = time.perf_counter()
            action = np.asarray(policy(obs))
            call_s.append(time.perf_counter() - start)
            obs, reward, terminated, truncated, info = env.step(action)
            total += reward
            collisions += int(obs[15] > 0 or obs[16] > 0)
            min_distance = min(min_distance, info["distance"])
            if terminated or truncated:
                break
        fields["reached"].append(info["reached"])
        fields["held"].append(info["held"])
        fields["final_distance"].append(info["distance"])
        fields["min_distance"].append(min_distance)
        fields["episode_return"].append(total)
        fields["collision_steps"].append(collisions)
    return EvalMetrics(**{k: np.asarray(v) for k, v in fields.items()}), np.asarray(call_s)


def time_policy(policy: Callable, observations: np.ndarray, block: Callable = lambda x: x) -> np.ndarray:
    """Seconds per batch-1 call of ``policy`` over ``observations`` (n, 18), after 50 warm-up calls.

    ``block`` waits for the result (``jax.block_until_ready`` for device arrays), so that
    asynchronous dispatch is not mistaken for execution.
    """
    import time

    for obs in observations[:50]:
        block(policy(obs))
    times = np.empty(len(observations))
    for i, obs in enumerate(observations):
        start = time.perf_counter()
        block(policy(obs))
        times[i] = time.perf_counter() - start
    return times


def visited_observations(env: Reacher3D, policy: Callable[[jax.Array], jax.Array], episodes: int, steps: int, seed: int):
    """(episodes, 18) float32: one observation per random-target episode, at a random step of it.

    Each episode (fresh start and target from ``seed``) runs ``steps`` steps under ``policy``;
    the observation is drawn uniformly from those steps, so the set covers the reaching
    motion and the hold, not only the start at rest. ``steps`` must not exceed the env's
    episode length (no reset happens inside the window).
    """
    if steps > env.episode_length:
        raise ValueError(f"steps ({steps}) must not exceed the episode length ({env.episode_length})")
    key_reset, key_pick = jax.random.split(jax.random.PRNGKey(seed))

    @jax.jit
    def rollout(keys):
        state = jax.vmap(env.reset)(keys)

        def body(state, _):
            return jax.vmap(env.step)(state, policy(state.obs)), state.obs

        return jax.lax.scan(body, state, None, length=steps)[1]  # (steps, episodes, 18)

    trajectory = rollout(jax.random.split(key_reset, episodes))
    pick = jax.random.randint(key_pick, (episodes,), 0, steps)
    return np.asarray(trajectory[pick, jnp.arange(episodes)], np.float32)
