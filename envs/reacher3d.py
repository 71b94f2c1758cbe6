"""The 3-DoF reacher on MuJoCo MJX: pure, jittable, vmappable ``reset`` and ``step``.

Finished episodes reset inside ``step``; the observation before the reset is kept in
``EnvState.final_obs`` for bootstrapping through the time limit, and the finished episode's
metrics in ``EnvState.last_episode`` (valid where ``EnvState.episode_done``).

Bad actions under jit: a step cannot raise, so non-finite action entries are replaced by
zero torque, the step is counted in ``EpisodeMetrics.bad_action_steps``, and finite actions
are clipped into [-1, 1]. A wrongly shaped action is a trace-time ``ValueError``.

Sensors: the arm's touch sensor is part of the model (classic MuJoCo computes it), but no
observation, reward or metric reads it, and in MJX it costs the contact forces and their
rays at every step (about half of the step on a CPU, 1-2% on a GPU), so ``Reacher3D`` skips
sensor evaluation unless built with ``sensors=True``; ``data.sensordata`` then stays zero.

Moving targets (``target_motion``): ``"fixed"`` keeps one target per episode (the paper's
task). ``"jumps"`` holds each target for a random number of steps (uniform in
``dwell_steps``), then jumps to a fresh target from ``task.target_from_uniform``. ``"glides"``
holds likewise, then moves the target from where it is to a fresh one along a minimum-jerk
path, s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash and Hogan 1985, as the synthetic IMU
reaches of ``snntd3_jax.imu.synthetic``), over a random number of steps (uniform in
``glide_steps``), and holds the new target again. The target moves at the start of a step,
before the physics, so the step's reward, observation and metrics use the target of that
step, and the mocap body follows it. Randomness comes from the key in the state. With moving
targets the metrics are on the then-current target: "reached" means within the radius of
the target of some step, "held" within the radius of the current target over the episode's
last HOLD_STEPS steps; the reward's "reached before" flag is likewise not cleared by a move.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
from flax import struct
from envs._mjx import mjx

from envs import small_linalg, task
from envs.model import load_model


@struct.dataclass
class EpisodeMetrics:
    """Running per-episode figures (all scalars)."""

    episode_return: jax.Array  # () float32, sum of rewards so far
    length: jax.Array  # () int32, steps taken
    distance: jax.Array  # () float32, current fingertip-to-target distance, m
    min_distance: jax.Array  # () float32, m
    reached: jax.Array  # () bool, within the success radius at some step
    hold_steps: jax.Array  # () int32, consecutive steps within the radius up to now
    ground_steps: jax.Array  # () int32, steps with the ground-collision flag
    self_steps: jax.Array  # () int32, steps with the self-collision flag
    bad_action_steps: jax.Array  # () int32, steps whose action had a NaN or inf

    @property
    def held(self) -> jax.Array:
        """Within the success radius over the last HOLD_STEPS steps."""
        return self.hold_steps >= task.HOLD_STEPS


TARGET_MOTIONS = ("fixed", "jumps", "glides")


@struct.dataclass
class TargetMotion:
    """Where a moving target goes next (all zeros and unused for ``target_motion="fixed"``)."""

    goal: jax.Array  # (3,) metres, the next target (already drawn)
    start: jax.Array  # (3,) metres, where the current glide started
    hold_left: jax.Array  # () int32, steps of holding left before the next move
    glide_steps: jax.Array  # () int32, duration of the current glide (0: holding)
    glide_t: jax.Array  # () int32, steps of the current glide done


def minimum_jerk(tau: jax.Array) -> jax.Array:
    """Minimum-jerk progress s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (clipped)."""
    tau = jnp.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


@struct.dataclass
class EnvState:
    """One environment (add a leading axis under vmap)."""

    data: mjx.Data
    target: jax.Array  # (3,) metres
    obs: jax.Array  # (18,) observation to act on (after an automatic reset)
    final_obs: jax.Array  # (18,) observation reached by the last step, before any reset
    reward: jax.Array  # () float32, reward of the last step
    done: jax.Array  # () bool, termination (a non-finite physics state)
    truncated: jax.Array  # () bool, the time limit ended the episode
    steps: jax.Array  # () int32, steps in the current episode
    metrics: EpisodeMetrics  # running figures of the current episode
    last_episode: EpisodeMetrics  # figures of the episode that ended at the last step
    episode_done: jax.Array  # () bool, an episode ended at the last step
    key: jax.Array  # PRNG key for automatic resets (and target moves)
    motion: TargetMotion  # moving-target state (zeros for target_motion="fixed")


def _still(target: jax.Array) -> TargetMotion:
    zi = jnp.zeros((), jnp.int32)
    return TargetMotion(goal=target, start=target, hold_left=zi, glide_steps=zi, glide_t=zi)


def _zero_metrics(distance: jax.Array) -> EpisodeMetrics:
    zi = jnp.zeros((), jnp.int32)
    return EpisodeMetrics(
        episode_return=jnp.zeros((), jnp.float32),
        length=zi,
        distance=distance,
        min_distance=distance,
        reached=jnp.zeros((), bool),
        hold_steps=zi,
        ground_steps=zi,
        self_steps=zi,
        bad_action_steps=zi,
    )


# The mjx.Data fields that mjx.step reads as inputs (MuJoCo's integration state, controls and
# applied forces). Everything else in mjx.Data is recomputed from these by the next step, so
# an automatic reset only has to select these: a where over the whole of mjx.Data (about 4 kB
# an env) would double the memory traffic of the reset for nothing.
_DATA_INPUTS = ("time", "qpos", "qvel", "act", "history", "qacc_warmstart", "plugin_state", "ctrl",
                "qfrc_applied", "xfrc_applied", "eq_active", "mocap_pos", "mocap_quat", "userdata")


RESET_FIELDS = ("inputs", "all")


def select_reset(finished: jax.Array, fresh: EnvState, stepped: EnvState, fields: str = "inputs") -> EnvState:
    """``fresh`` where ``finished`` else ``stepped``. Of mjx.Data, ``fields="inputs"`` selects only the
    input fields (the rest is recomputed from them by the next step), ``"all"`` every field."""
    where = lambda a, b: jnp.where(finished, a, b)  # noqa: E731
    if fields == "all":
        return jax.tree.map(where, fresh, stepped)
    data = stepped.data.replace(**{f: where(getattr(fresh.data, f), getattr(stepped.data, f)) for f in _DATA_INPUTS})
    rest = jax.tree.map(where, fresh.replace(data=None), stepped.replace(data=None))
    return rest.replace(data=data)


class Reacher3D:
    """The MJX environment. ``observation_size == 18``, ``action_size == 3``."""

    observation_size = task.OBSERVATION_SIZE
    action_size = task.ACTION_SIZE

    def __init__(
        self,
        xml_path: str | os.PathLike | None = None,
        episode_length: int = task.EPISODE_STEPS,
        success_radius: float = task.SUCCESS_RADIUS,
        sensors: bool = False,
        target_motion: str = "fixed",
        dwell_steps: tuple[int, int] = (100, 200),
        glide_steps: tuple[int, int] = (80, 150),
        target_elevation: str = "volume",
        start_poses: str = "task",
        unrolled_linalg: bool = True,
        reset_fields: str = "inputs",
    ):
        """``target_motion``: "fixed", "jumps" or "glides" (module docstring); ``dwell_steps``
        and ``glide_steps``: inclusive (low, high) step ranges, drawn uniformly, of the target's
        dwell before each move (mean 1.5 s by default) and of a glide (0.8-1.5 s); ``target_elevation``:
        how fresh targets are drawn, "volume" (the task's) or "angle" (``task.target_from_uniform``);
        ``start_poses``: "task" (the task's start poses), "wide" (``task.wide_start_qpos_from_uniform``)
        "elbow_up" (``task.elbow_up_start_qpos_from_uniform``: half the episodes near the
        elbow-up pose nearest their target) or "trap" (``task.trap_start_qpos_from_uniform``: near
        that pose where it cannot reach the target, else the task's); ``unrolled_linalg``: trace ``mjx.step`` with MJX's
        dense Cholesky factor and solve written out as fused arithmetic
        (``small_linalg.unrolled_cholesky``; the default, 1.4x the env steps/s at 256 and 4,096
        envs on an H200, benchmarks/pages/env.md) or, with False, as library calls
        (cuSOLVER/cuBLAS on a GPU): the same physics to float32 rounding; ``reset_fields``: what an
        automatic reset selects of mjx.Data, its input fields ("inputs", the default, as fast) or
        all of them ("all"; ``select_reset``)."""
        if episode_length < 1:
            raise ValueError(f"episode_length must be >= 1, got {episode_length}")
        if not success_radius > 0:
            raise ValueError(f"success_radius must be > 0, got {success_radius}")
        if target_motion not in TARGET_MOTIONS:
            raise ValueError(f"target_motion must be one of {', '.join(TARGET_MOTIONS)}, got {target_motion!r}")
        if target_elevation not in task.TARGET_ELEVATIONS:
            raise ValueError(f"target_elevation must be one of {', '.join(task.TARGET_ELEVATIONS)}, got {target_elevation!r}")
        if start_poses not in task.START_POSES:
            raise ValueError(f"start_poses must be one of {', '.join(task.START_POSES)}, got {start_poses!r}")
        if reset_fields not in RESET_FIELDS:
            raise ValueError(f"reset_fields must be one of {', '.join(RESET_FIELDS)}, got {reset_fields!r}")
        for name, (low, high) in (("dwell_steps", dwell_steps), ("glide_steps", glide_steps)):
            if not 1 <= int(low) <= int(high):
                raise ValueError(f"{name} must be (low, high) with 1 <= low <= high, got {(low, high)}")
        self.target_motion = target_motion
        self.target_elevation = target_elevation
        self.start_poses = start_poses
        self.unrolled_linalg = bool(unrolled_linalg)
        self.reset_fields = reset_fields
        self.dwell_steps = (int(dwell_steps[0]), int(dwell_steps[1]))
        self.glide_steps = (int(glide_steps[0]), int(glide_steps[1]))
        self.mj_model = load_model(xml_path)
        if not sensors:
            self.mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        self.episode_length = int(episode_length)
        self.success_radius = float(success_radius)
        self.refresh_model()

    def refresh_model(self) -> None:
        """Puts ``mj_model`` on the device again, after its options were changed (e.g. the solver)."""
        self.model = mjx.put_model(self.mj_model)
        self._blank = mjx.make_data(self.model)

    # -- construction ------------------------------------------------------------------
    def reset(self, key: jax.Array) -> EnvState:
        """A new episode: random collision-free start at rest, random target."""
        key, k_pose, k_target = jax.random.split(key, 3)
        qpos = task.start_qpos_from_uniform(jax.random.uniform(k_pose, (3,)), jnp)
        target = task.target_from_uniform(jax.random.uniform(k_target, (3,)), jnp, self.target_elevation)
        if self.start_poses != "task":
            u_alt = jax.random.uniform(jax.random.fold_in(k_pose, 1), (3,))
            qpos = task.training_start_qpos(self.start_poses, u_alt, target, qpos, jnp)
        return self.reset_to(qpos, jnp.zeros(3), target, key)

    def reset_to(self, qpos, qvel, target, key: jax.Array | None = None) -> EnvState:
        """A new episode from an explicit start: qpos, qvel (3,) and target (3,) in metres."""
        qpos = jnp.asarray(qpos, jnp.float32).reshape(3)
        qvel = jnp.asarray(qvel, jnp.float32).reshape(3)
        target = jnp.asarray(target, jnp.float32).reshape(3)
        key = jax.random.PRNGKey(0) if key is None else key
        if self.target_motion == "fixed":
            motion = _still(target)
        else:
            key, k_motion = jax.random.split(key)
            motion = self._next_move(_still(target), target, k_motion)
        data = self._blank.replace(qpos=qpos, qvel=qvel, mocap_pos=target[None, :])
        obs, distance, _, _ = self._observe(qpos, qvel, target)
        false = jnp.zeros((), bool)
        metrics = _zero_metrics(distance)
        return EnvState(
            data=data,
            target=target,
            obs=obs,
            final_obs=obs,
            reward=jnp.zeros((), jnp.float32),
            done=false,
            truncated=false,
            steps=jnp.zeros((), jnp.int32),
            metrics=metrics,
            last_episode=metrics,
            episode_done=false,
            key=key,
            motion=motion,
        )

    # -- moving targets ----------------------------------------------------------------
    def _next_move(self, motion: TargetMotion, target: jax.Array, key: jax.Array) -> TargetMotion:
        """Holding at ``target``: a fresh goal and a fresh hold."""
        k_goal, k_hold = jax.random.split(key)
        goal = task.target_from_uniform(jax.random.uniform(k_goal, (3,)), jnp, self.target_elevation).astype(jnp.float32)
        hold = jax.random.randint(k_hold, (), self.dwell_steps[0], self.dwell_steps[1] + 1, jnp.int32)
        return motion.replace(goal=goal, start=target, hold_left=hold, glide_steps=jnp.zeros((), jnp.int32),
                              glide_t=jnp.zeros((), jnp.int32))

    def _move_target(self, target: jax.Array, motion: TargetMotion, key: jax.Array):
        """The target of this step and the motion state after it."""
        gliding = motion.glide_steps > 0
        hold_left = jnp.where(gliding, motion.hold_left, motion.hold_left - 1)
        begin = ~gliding & (hold_left <= 0)
        k_glide, k_next = jax.random.split(key)
        if self.target_motion == "jumps":
            arrived = begin
            new_target = jnp.where(begin, motion.goal, target)
            moved = motion.replace(hold_left=hold_left)
        else:
            duration = jax.random.randint(k_glide, (), self.glide_steps[0], self.glide_steps[1] + 1, jnp.int32)
            glide_steps = jnp.where(begin, duration, motion.glide_steps)
            start = jnp.where(begin, target, motion.start)
            glide_t = jnp.where(begin, 1, jnp.where(gliding, motion.glide_t + 1, 0))
            on_path = start + (motion.goal - start) * minimum_jerk(glide_t / jnp.maximum(glide_steps, 1))
            arrived = (glide_steps > 0) & (glide_t >= glide_steps)
            new_target = jnp.where(arrived, motion.goal, jnp.where(glide_steps > 0, on_path, target))
            moved = motion.replace(start=start, hold_left=hold_left, glide_steps=glide_steps, glide_t=glide_t)
        fresh = self._next_move(moved, new_target, k_next)
        motion = jax.tree.map(lambda a, b: jnp.where(arrived, a, b), fresh, moved)
        return new_target.astype(jnp.float32), motion

    # -- dynamics ----------------------------------------------------------------------
    def _observe(self, qpos, qvel, target):
        _, tip = task.forward_kinematics(qpos, jnp)
        ground, self_collision = task.collision_flags(qpos, jnp)
        distance = jnp.linalg.norm(target - tip)
        within = (distance < self.success_radius).astype(jnp.float32)
        obs = task.observation(qpos, qvel, target, tip, ground, self_collision, within, jnp)
        return obs.astype(jnp.float32), distance, ground, self_collision

    def physics_step(self, data: mjx.Data) -> mjx.Data:
        """``mjx.step`` on this env's model, with the unrolled Cholesky if the env was built so."""
        with small_linalg.unrolled_cholesky(self.unrolled_linalg):  # False: the library calls, under the same lock
            return mjx.step(self.model, data)

    def step(self, state: EnvState, action: jax.Array) -> EnvState:
        """One control period (0.01 s) under ``action`` (3,) in [-1, 1]; resets finished episodes."""
        action = jnp.asarray(action, jnp.float32)
        if action.shape != (self.action_size,):
            raise ValueError(f"action must have shape (3,) per environment, got {action.shape}")
        finite = jnp.isfinite(action)
        bad_action = ~jnp.all(finite)
        action = jnp.clip(jnp.where(finite, action, 0.0), -1.0, 1.0)

        key, reset_key = jax.random.split(state.key)
        if self.target_motion == "fixed":
            target, motion, data_in = state.target, state.motion, state.data.replace(ctrl=action)
        else:
            key, motion_key = jax.random.split(key)
            target, motion = self._move_target(state.target, state.motion, motion_key)
            data_in = state.data.replace(ctrl=action, mocap_pos=target[None, :])
        data = self.physics_step(data_in)
        obs, distance, ground, self_collision = self._observe(data.qpos, data.qvel, target)
        physics_ok = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
        within = distance < self.success_radius

        m = state.metrics
        reward = task.reward(
            distance, action, ground, self_collision, m.reached.astype(jnp.float32), self.success_radius, jnp
        )
        reward = jnp.where(physics_ok, reward, 0.0).astype(jnp.float32)
        metrics = EpisodeMetrics(
            episode_return=m.episode_return + reward,
            length=m.length + 1,
            distance=distance,
            min_distance=jnp.minimum(m.min_distance, distance),
            reached=m.reached | within,
            hold_steps=jnp.where(within, m.hold_steps + 1, 0),
            ground_steps=m.ground_steps + (ground > 0),
            self_steps=m.self_steps + (self_collision > 0),
            bad_action_steps=m.bad_action_steps + bad_action,
        )
        steps = state.steps + 1
        done = ~physics_ok
        truncated = (steps >= self.episode_length) & ~done
        finished = done | truncated

        stepped = state.replace(
            data=data,
            target=target,
            motion=motion,
            obs=jnp.where(physics_ok, obs, 0.0),
            final_obs=jnp.where(physics_ok, obs, 0.0),
            reward=reward,
            done=done,
            truncated=truncated,
            steps=steps,
            metrics=metrics,
            key=key,
        )
        after = select_reset(finished, self.reset(reset_key), stepped, self.reset_fields)
        return after.replace(
            final_obs=stepped.final_obs,
            reward=reward,
            done=done,
            truncated=truncated,
            last_episode=jax.tree.map(lambda a, b: jnp.where(finished, a, b), metrics, state.last_episode),
            episode_done=finished,
            key=key,
        )
