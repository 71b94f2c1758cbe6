"""The same reaching task on classic MuJoCo, behind the gymnasium API (``Reacher3D-v0``).

Observation, reward, collision flags and target sampling come from ``envs.task``, the code
the MJX environment uses. The target can be moved during an episode (``set_target``), which
the IMU replay does at the IMU rate.
"""

from __future__ import annotations

import math
import os
import types

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from envs import task
from envs.model import load_model


def _scalar_where(cond, x, y):
    """``numpy.where`` for one numpy-bool condition between two float64 (or two bool) scalars."""
    if type(cond) is np.bool_:
        kinds = {type(x), type(y)}
        if kinds <= {np.float64, float}:
            return np.float64(x if cond else y)
        if kinds == {np.bool_}:
            return x if cond else y
    return np.where(cond, x, y)


def _scalar_numpy() -> types.SimpleNamespace:
    """numpy as ``envs.task`` uses it, faster on the one arm's (3,) arrays and scalars.

    The task's formulas go through an array namespace so that MJX and this env share them;
    on single joint vectors numpy's Python-level wrappers (``sum``, ``clip``, ``stack``,
    ``where``) cost more than the arithmetic. Here they are the underlying ufuncs, or plain
    selection for scalars, which compute the same float64 values bit for bit
    (tests/envs/test_classic.py checks it against numpy itself).
    """
    ns = types.SimpleNamespace(**{name: getattr(np, name) for name in dir(np) if not name.startswith("__")})
    ns.sum = lambda x, axis=None: np.add.reduce(x, axis=axis)
    ns.clip = lambda x, lo, hi: np.minimum(np.maximum(x, lo), hi)
    ns.stack = lambda arrays, axis=0: (
        np.array(arrays) if axis == -1 and all(type(a) is np.float64 for a in arrays) else np.stack(arrays, axis=axis)
    )
    ns.where = _scalar_where
    return ns


SCALAR_NUMPY = _scalar_numpy()


class Reacher3DEnv(gym.Env):
    """Classic-MuJoCo twin of ``envs.Reacher3D``; one control period is 0.01 s."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": int(round(1.0 / task.CONTROL_DT))}

    def __init__(
        self,
        xml_path: str | os.PathLike | None = None,
        episode_length: int = task.EPISODE_STEPS,
        success_radius: float = task.SUCCESS_RADIUS,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        start_poses: str = "task",
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if start_poses not in task.START_POSES:
            raise ValueError(f"start_poses must be one of {', '.join(task.START_POSES)}, got {start_poses!r}")
        self.start_poses = start_poses
        self.model = load_model(xml_path)
        self.data = mujoco.MjData(self.model)
        self.episode_length = int(episode_length)
        self.success_radius = float(success_radius)
        self.render_mode = render_mode
        self._size = (height, width)
        self._renderer = None
        self._target_mocap = self.model.body("target").mocapid[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, (task.OBSERVATION_SIZE,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (task.ACTION_SIZE,), np.float32)
        self.target = np.zeros(3)
        self.steps = 0
        self.reached = False
        self.hold_steps = 0

    # -- state -------------------------------------------------------------------------
    def _observe(self):
        obs, distance, ground, self_collision, _ = self._state()
        return obs, distance, ground, self_collision

    def kinematics(self) -> tuple:
        """(qpos, qvel, fingertip, ground flag, self-collision flag) of the current state: the part of
        an observation that does not depend on the target."""
        xp = SCALAR_NUMPY
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        elbow, tip = task.forward_kinematics(qpos, xp)
        ground, self_collision = task.collision_flags_at(elbow, tip, xp)
        return qpos, qvel, tip, ground, self_collision

    def _state(self, kinematics=None):
        """(obs, distance to the target m, ground and self-collision flags, fingertip (3,) m)."""
        xp = SCALAR_NUMPY
        qpos, qvel, tip, ground, self_collision = self.kinematics() if kinematics is None else kinematics
        delta = self.target - tip
        distance = math.sqrt(delta.dot(delta))  # what numpy.linalg.norm computes for a vector
        within = np.float64(distance < self.success_radius)
        obs = task.observation(qpos, qvel, self.target, tip, ground, self_collision, within, xp)
        return obs.astype(np.float32), distance, ground, self_collision, tip

    def fingertip(self) -> np.ndarray:
        """Fingertip position (3,) in metres, from the same kinematics as the observation."""
        return task.forward_kinematics(self.data.qpos.copy(), SCALAR_NUMPY)[1]

    def set_target(self, xyz) -> None:
        """Moves the target to ``xyz`` (3,) metres; takes effect from the next observation."""
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
            raise ValueError(f"target must be 3 finite numbers, got {xyz!r}")
        self.target = xyz.copy()
        self.data.mocap_pos[self._target_mocap] = self.target

    def reset_to(self, qpos, qvel, target) -> np.ndarray:
        """Starts an episode from explicit qpos, qvel (3,) and target (3,); returns the obs."""
        qpos = np.asarray(qpos, dtype=np.float64).reshape(3)
        qvel = np.asarray(qvel, dtype=np.float64).reshape(3)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        self.set_target(target)
        mujoco.mj_forward(self.model, self.data)
        self.steps = 0
        self.reached = False
        self.hold_steps = 0
        return self._observe()[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        u_pose, u_target = self.np_random.random(3), self.np_random.random(3)
        qpos = task.start_qpos_from_uniform(u_pose, np)
        target = task.target_from_uniform(u_target, np)
        if self.start_poses != "task":  # drawn after the target, so that the targets stay those of "task"
            qpos = task.training_start_qpos(self.start_poses, self.np_random.random(3), target, qpos, np)
        obs = self.reset_to(qpos, np.zeros(3), target)
        return obs, self._info(float(np.linalg.norm(self.target - self.fingertip())))

    def _info(self, distance: float) -> dict:
        return {
            "distance": distance,
            "reached": self.reached,
            "held": self.hold_steps >= task.HOLD_STEPS,
            "target": self.target.copy(),
        }

    def advance(self, action) -> None:
        """The physics of one control period under ``action`` (3,), clipped to [-1, 1]; no observation.

        The target is a mocap body without contacts, so the physics does not depend on it: a
        caller may advance before it knows the coming target, then ``set_target`` and ``observe``.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (task.ACTION_SIZE,):
            raise ValueError(f"action must have shape (3,), got {action.shape}")
        if not np.isfinite(action).all():
            raise ValueError(f"action must be finite, got {action}")
        self.data.ctrl[:] = np.minimum(np.maximum(action, -1.0), 1.0)
        mujoco.mj_step(self.model, self.data)

    def observe(self, kinematics=None) -> tuple[np.ndarray, np.ndarray]:
        """(observation (18,) float32 of the current state and target, fingertip (3,) m);
        ``kinematics``: what ``kinematics()`` returned for the current state, if computed before."""
        obs, _, _, _, tip = self._state(kinematics)
        return obs, tip

    def step(self, action):
        self.advance(action)
        action = np.minimum(np.maximum(np.asarray(action, dtype=np.float64), -1.0), 1.0)
        obs, distance, ground, self_collision = self._observe()
        reward = float(
            task.reward(
                np.float64(distance),
                action,
                ground,
                self_collision,
                float(self.reached),
                self.success_radius,
                SCALAR_NUMPY,
            )
        )
        within = distance < self.success_radius
        self.reached = self.reached or within
        self.hold_steps = self.hold_steps + 1 if within else 0
        self.steps += 1
        terminated = not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())
        truncated = self.steps >= self.episode_length and not terminated
        return obs, reward, terminated, truncated, self._info(distance)

    # -- rendering ---------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, *self._size)
        self._renderer.update_scene(self.data, camera="overview")
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
