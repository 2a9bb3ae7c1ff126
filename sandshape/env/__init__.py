"""The shaping environment: Gymnasium env, batched VecEnv, rewards and observations."""

import gymnasium as gym

from sandshape.env.config import EnvConfig, HeightSourceKind, RewardConfig, ShapingReward
from sandshape.env.core import ShapingCore
from sandshape.env.episodes import EpisodeSpec, paired_episode, sample_episode
from sandshape.env.sand_env import SandShapingEnv
from sandshape.env.vec_env import SandShapingVecEnv

ENV_ID = "sandshape/SandShaping-v0"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="sandshape.env.sand_env:SandShapingEnv")

__all__ = [
    "ENV_ID",
    "EnvConfig",
    "EpisodeSpec",
    "HeightSourceKind",
    "RewardConfig",
    "SandShapingEnv",
    "SandShapingVecEnv",
    "ShapingCore",
    "ShapingReward",
    "paired_episode",
    "sample_episode",
]
