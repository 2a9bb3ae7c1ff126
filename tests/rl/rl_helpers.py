"""Small, fast training configurations shared by the RL tests."""

from __future__ import annotations

import numpy as np
import torch

from sandshape.env.config import EnvConfig
from sandshape.env.observations import observation_space
from sandshape.rl.config import TrainConfig, variant_config


def tiny_config(**overrides) -> TrainConfig:
    """A run of a few hundred transitions that still goes through every stage."""
    options = dict(
        steps=160,
        envs=4,
        buffer_size=4000,
        batch_size=32,
        net_arch=(32, 32),
        learning_starts=0,
        gradient_steps=1,
        demos=4,  # as many demonstration transitions as the run's own 160
        bc_steps=20,
        bc_batch_size=64,
        critic_warmup=5,
        eval_every=80,
        eval_episodes=4,
        val_fraction=0.2,
    )
    options.update(overrides)
    return variant_config("fast", **options)


def random_obs(
    batch: int, seed: int = 0, config: EnvConfig | None = None
) -> dict[str, torch.Tensor]:
    rng = np.random.default_rng(seed)
    space = observation_space(config or EnvConfig())
    obs = {k: rng.uniform(-1, 1, size=(batch, *v.shape)) for k, v in space.items()}
    for key in ("ee_mask", "goal_mask"):
        obs[key] = (obs[key] > 0.6).astype(np.float64)
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in obs.items()}
