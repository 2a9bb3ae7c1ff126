"""Reinforcement learning: encoders, compact replay, training, safe policy files, the RL strategy.

Importing this package is light; torch and Stable-Baselines3 load only in the modules that need
them (:mod:`sandshape.rl.encoders`, :mod:`sandshape.rl.policy_file`, :mod:`sandshape.rl.train`).
"""

from sandshape.rl.config import (
    ALGORITHMS,
    PRESETS,
    VARIANTS,
    EncoderSpec,
    TrainConfig,
    variant_config,
)
from sandshape.rl.errors import PolicyFileError

__all__ = [
    "ALGORITHMS",
    "PRESETS",
    "VARIANTS",
    "EncoderSpec",
    "PolicyFileError",
    "TrainConfig",
    "variant_config",
]
