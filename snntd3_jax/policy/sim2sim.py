"""Sim-to-sim on identical episodes: MJX and classic MuJoCo from the same starts and targets.

``run_sim2sim`` draws every episode's start pose and target once, from one seed and through
the task's own samplers (``envs.task``), rounds them to float32 so that both backends hold the
very same numbers (MJX runs in float32, classic MuJoCo in float64), and runs each episode on
both: vmapped over all episodes on MJX (``Reacher3D.reset_to``), and on classic MuJoCo in
lockstep chunks of ``Reacher3D-v0`` (``Reacher3DEnv.reset_to``). The same deterministic policy
function acts on both, one batched call per step. What remains between the two runs of an
episode is the backends: MJX's float32 physics against MuJoCo's float64 on the same MJCF and
solver options.

Per episode and backend: reached (within the success radius at some step), held (within it
over the last ``HOLD_STEPS`` steps) and the final distance; the agreement of the two runs on
reached and on held (both, only MJX, only classic, neither); and the observation divergence:
the largest absolute difference over the 15 continuous values at every step, and the steps
at which one of the three 0/1 flags (ground, self-collision, within the radius) differs.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from envs import Reacher3D, Reacher3DEnv, task

DIVERGENCE_STEPS = (0, 1, 10, 50, 100, 200, 300, 400, 500)  # steps reported in the summary
FLAGS = 15  # observation index of the first of the three 0/1 flags
OBSERVATION_GROUPS = {  # the observed values as envs.task.observation lays them out
    "joint_cos_sin": slice(0, 6),
    "joint_velocity_x0.1": slice(6, 9),
    "target": slice(9, 12),
    "fingertip_to_target_x20": slice(12, 15),
}


@dataclasses.dataclass
class BackendRun:
    """Per-episode results on one backend (leading axis: episode)."""

    reached: np.ndarray  # (E,) bool
    held: np.ndarray  # (E,) bool
    final_distance: np.ndarray  # (E,) metres, after the last step
    min_distance: np.ndarray  # (E,) metres
    failed: np.ndarray  # (E,) bool: the physics went non-finite (the episode's results are then void)
    observations: np.ndarray  # (E, L + 1, 18) float32: the start, then after each step


@dataclasses.dataclass
class Sim2SimResult:
    """Both backends on the same episodes, and how far apart they ended up."""

    seed: int
    episode_length: int
    success_radius: float
    start_qpos: np.ndarray  # (E, 3) rad, float32-representable
    target: np.ndarray  # (E, 3) metres, float32-representable
    mjx: BackendRun
    classic: BackendRun

    @property
    def episodes(self) -> int:
        return int(self.start_qpos.shape[0])

    @property
    def divergence(self) -> np.ndarray:
        """(E, L + 1): the largest absolute difference of the 15 continuous observed values at each step.

        Joint cos/sin, velocities (x 0.1), target and fingertip-to-target vector (x 20: 0.01 is
        half a millimetre); the three 0/1 flags are counted by ``flag_mismatch`` instead.
        """
        m, c = self.mjx.observations[..., :FLAGS], self.classic.observations[..., :FLAGS]
        return np.max(np.abs(m.astype(np.float64) - c), axis=-1)

    @property
    def flag_mismatch(self) -> np.ndarray:
        """(E, L + 1) bool: a ground, self-collision or within-radius flag differs at that step."""
        m, c = self.mjx.observations[..., FLAGS:], self.classic.observations[..., FLAGS:]
        return np.any(m != c, axis=-1)

    def _group_divergence(self) -> dict[str, np.ndarray]:
        diff = np.abs(self.mjx.observations.astype(np.float64) - self.classic.observations)
        return {name: np.max(diff[..., sl], axis=(1, 2)) for name, sl in OBSERVATION_GROUPS.items()}

    def agreement(self, field: str) -> dict[str, int]:
        """Counts of episodes by outcome on the two backends, for ``reached`` or ``held``."""
        m, c = getattr(self.mjx, field), getattr(self.classic, field)
        return {
            "both": int(np.sum(m & c)),
            "only_mjx": int(np.sum(m & ~c)),
            "only_classic": int(np.sum(~m & c)),
            "neither": int(np.sum(~m & ~c)),
        }

    def summary(self) -> dict:
        """Rates, agreement tables and divergence quantiles as plain numbers (for JSON)."""
        gap_mm = 1e3 * np.abs(self.mjx.final_distance - self.classic.final_distance)
        div = self.divergence
        steps = [s for s in DIVERGENCE_STEPS if s <= self.episode_length]
        first_apart = np.argmax(div > 1e-2, axis=1).astype(float)
        first_apart[~np.any(div > 1e-2, axis=1)] = np.nan
        return {
            "episodes": self.episodes,
            "seed": self.seed,
            "episode_length": self.episode_length,
            "success_radius_m": self.success_radius,
            "mjx": _rates(self.mjx),
            "classic": _rates(self.classic),
            "agreement": {
                "reached": self.agreement("reached"),
                "held": self.agreement("held"),
                "reached_same_rate": float(np.mean(self.mjx.reached == self.classic.reached)),
                "held_same_rate": float(np.mean(self.mjx.held == self.classic.held)),
            },
            "final_distance_gap_mm": {
                "median": float(np.median(gap_mm)),
                "p95": float(np.percentile(gap_mm, 95)),
                "max": float(np.max(gap_mm)),
            },
            "observation_divergence": {
                "initial_max": float(np.max(div[:, 0])),
                "by_step": {
                    str(s): {
                        "median": float(np.median(div[:, s])),
                        "p95": float(np.percentile(div[:, s], 95)),
                        "max": float(np.max(div[:, s])),
                    }
                    for s in steps
                },
                "episodes_apart_by_0.01": int(np.sum(np.isfinite(first_apart))),
                "first_step_apart_by_0.01_median": None
                if not np.any(np.isfinite(first_apart))
                else float(np.nanmedian(first_apart)),
                # per group of observed values: each episode's largest difference over its steps
                "episode_max_by_group": {
                    name: {
                        "median": float(np.median(group)),
                        "p95": float(np.percentile(group, 95)),
                        "max": float(np.max(group)),
                    }
                    for name, group in self._group_divergence().items()
                },
                "flag_mismatch_step_rate": float(np.mean(self.flag_mismatch)),
                "episodes_with_a_flag_mismatch": int(np.sum(np.any(self.flag_mismatch, axis=1))),
            },
        }


def _rates(run: BackendRun) -> dict:
    return {
        "reached_rate": float(np.mean(run.reached)),
        "held_rate": float(np.mean(run.held)),
        "final_distance_mm_median": float(1e3 * np.median(run.final_distance)),
        "failed_episodes": int(np.sum(run.failed)),
    }


def draw_episodes(episodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Start poses (E, 3) rad and targets (E, 3) m from the task's samplers, in float32 values.

    Stored as float64 arrays whose values are float32 numbers, so that MJX (float32) and
    classic MuJoCo (float64) start from exactly the same state.
    """
    rng = np.random.default_rng(np.random.SeedSequence([0x5125, seed]))
    qpos = task.start_qpos_from_uniform(rng.random((episodes, 3)), np)
    target = task.target_from_uniform(rng.random((episodes, 3)), np)
    return qpos.astype(np.float32).astype(np.float64), target.astype(np.float32).astype(np.float64)


def run_mjx(env: Reacher3D, act: Callable[[jax.Array], jax.Array], qpos: np.ndarray, target: np.ndarray) -> BackendRun:
    """All episodes at once on MJX, from ``reset_to(qpos[i], 0, target[i])``, ``env.episode_length`` steps."""

    @jax.jit
    def rollout(qpos, target):
        start = jax.vmap(env.reset_to)(qpos, jnp.zeros_like(qpos), target)

        def body(state, _):
            state = jax.vmap(env.step)(state, act(state.obs))
            return state, (state.final_obs, state.done)  # the observation before any automatic reset

        state, (obs, done) = jax.lax.scan(body, start, None, length=env.episode_length)
        return start.obs, obs, done, state.last_episode

    start, obs, done, last = jax.device_get(rollout(jnp.asarray(qpos, jnp.float32), jnp.asarray(target, jnp.float32)))
    return BackendRun(
        reached=np.asarray(last.reached, bool),
        held=np.asarray(last.held, bool),
        final_distance=np.asarray(last.distance, np.float64),
        min_distance=np.asarray(last.min_distance, np.float64),
        failed=np.any(np.asarray(done), axis=0),
        observations=np.concatenate([np.asarray(start)[:, None], np.swapaxes(np.asarray(obs), 0, 1)], axis=1),
    )


def run_classic(
    make_env: Callable[[], Reacher3DEnv],
    act: Callable[[np.ndarray], np.ndarray],
    qpos: np.ndarray,
    target: np.ndarray,
    chunk: int = 250,
) -> BackendRun:
    """Every episode on classic MuJoCo, ``chunk`` envs in lockstep with one policy call per step."""
    n = len(qpos)
    envs = [make_env() for _ in range(min(chunk, n))]
    length = envs[0].episode_length
    out = {
        "reached": np.zeros(n, bool),
        "held": np.zeros(n, bool),
        "final_distance": np.zeros(n),
        "min_distance": np.full(n, np.inf),
        "failed": np.zeros(n, bool),
        "observations": np.zeros((n, length + 1, task.OBSERVATION_SIZE), np.float32),
    }
    for lo in range(0, n, len(envs)):
        idx = range(lo, min(lo + len(envs), n))
        obs = np.stack([env.reset_to(qpos[i], np.zeros(3), target[i]) for env, i in zip(envs, idx)])
        out["observations"][lo : lo + len(idx), 0] = obs
        alive = np.ones(len(idx), bool)
        for t in range(length):
            actions = np.asarray(act(obs), np.float64).reshape(len(idx), task.ACTION_SIZE)
            for j, (env, i) in enumerate(zip(envs, idx)):
                if not alive[j]:
                    continue  # a diverged episode keeps its last observation
                o, _, terminated, truncated, info = env.step(actions[j])
                obs[j] = o
                out["reached"][i], out["held"][i] = info["reached"], info["held"]
                out["final_distance"][i] = info["distance"]
                out["min_distance"][i] = min(out["min_distance"][i], info["distance"])
                out["failed"][i] = terminated
                alive[j] = not (terminated or truncated)
            out["observations"][lo : lo + len(idx), t + 1] = obs
    for env in envs:
        env.close()
    return BackendRun(**out)


def run_sim2sim(
    act_jax: Callable[[jax.Array], jax.Array],
    episodes: int,
    seed: int,
    episode_length: int = task.EPISODE_STEPS,
    success_radius: float = task.SUCCESS_RADIUS,
    act_numpy: Callable[[np.ndarray], np.ndarray] | None = None,
    chunk: int = 250,
    xml_path=None,
) -> Sim2SimResult:
    """Runs the same ``episodes`` (drawn from ``seed``) on MJX and on classic MuJoCo.

    ``act_jax`` maps observations (n, 18) to actions (n, 3) and is traced into the MJX
    rollout; the classic run calls it too (jitted, on the same device), unless ``act_numpy``
    is given.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    qpos, target = draw_episodes(episodes, seed)
    mjx_env = Reacher3D(xml_path=xml_path, episode_length=episode_length, success_radius=success_radius)
    mjx_run = run_mjx(mjx_env, act_jax, qpos, target)
    if act_numpy is None:
        jitted = jax.jit(act_jax)

        def act_numpy(obs):
            return np.asarray(jitted(jnp.asarray(obs, jnp.float32)))

    classic_run = run_classic(
        lambda: Reacher3DEnv(xml_path=xml_path, episode_length=episode_length, success_radius=success_radius),
        act_numpy,
        qpos,
        target,
        chunk,
    )
    return Sim2SimResult(
        seed=seed,
        episode_length=episode_length,
        success_radius=success_radius,
        start_qpos=qpos,
        target=target,
        mjx=mjx_run,
        classic=classic_run,
    )


def run_policy_sim2sim(policy, episodes: int, seed: int, success_radius: float | None = None, chunk: int = 250):
    """``run_sim2sim`` for a loaded ``snntd3_jax.policy.loader.Policy``, on the episode length it was trained for."""

    def act(obs):
        return policy.module.apply(policy.params, obs, policy.neuron)

    return run_sim2sim(
        act,
        episodes,
        seed,
        episode_length=policy.config.env.episode_length,
        success_radius=success_radius or policy.config.env.success_radius,
        chunk=chunk,
    )
