"""Registers ``sandshape/SandShaping-v0`` with Gymnasium by entry-point strings (nothing heavy
is imported); ``import sandshape`` runs it."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "sandshape/SandShaping-v0"


def register_envs() -> None:
    """Register the environment once, for ``gym.make`` and (vector entry point) ``gym.make_vec``."""
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="sandshape.env.sand_env:SandShapingEnv",
            vector_entry_point="sandshape.env.vector:SandShapingVectorEnv",
        )
