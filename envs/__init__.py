"""The 3-DoF reacher of Park et al. (2025): one MJCF, an MJX environment and a classic twin."""

import gymnasium as _gym

from envs._mjx import mjx as _mjx  # noqa: F401  (first, to import it quietly)

from envs import task
from envs.classic import Reacher3DEnv
from envs.model import ASSET, ModelLoadError, load_model
from envs.reacher3d import EnvState, EpisodeMetrics, Reacher3D, TargetMotion

if "Reacher3D-v0" not in _gym.registry:
    _gym.register(id="Reacher3D-v0", entry_point="envs.classic:Reacher3DEnv")

__all__ = ["ASSET", "EnvState", "EpisodeMetrics", "ModelLoadError", "Reacher3D", "Reacher3DEnv", "TargetMotion", "load_model", "task"]
