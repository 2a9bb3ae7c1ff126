"""Normalised observations: every entry lies in [-1, 1], maps channel-first."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from sandshape.env.config import EnvConfig

OBSERVATION_KEYS = ("ee_pos", "ee_pos_prev", "height_diff", "ee_mask", "goal_mask")


def observation_space(config: EnvConfig) -> spaces.Dict:
    """The observation space of one environment."""
    rows, cols = config.sand.grid_shape
    vector = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
    grid = spaces.Box(-1.0, 1.0, shape=(1, rows, cols), dtype=np.float32)
    return spaces.Dict(
        {
            "ee_pos": vector,
            "ee_pos_prev": vector,
            "height_diff": grid,
            "ee_mask": grid,
            "goal_mask": grid,
        }
    )


def action_space() -> spaces.Box:
    """Commanded end-effector increments ``(dx, dy, dz)``, each in [-1, 1] of ``max_delta``."""
    return spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)


def normalise_position(pos: np.ndarray, config: EnvConfig) -> np.ndarray:
    """End-effector positions ``(..., 3)`` [m] to [-1, 1] over the workspace."""
    low, high = np.asarray(config.workspace_low), np.asarray(config.workspace_high)
    return 2.0 * (pos - low) / (high - low) - 1.0


def denormalise_position(norm: np.ndarray, config: EnvConfig) -> np.ndarray:
    """Inverse of :func:`normalise_position`: [-1, 1] back to metres (float64)."""
    low, high = np.asarray(config.workspace_low), np.asarray(config.workspace_high)
    return low + (np.asarray(norm, dtype=np.float64) + 1.0) * 0.5 * (high - low)


def build_observation(
    ee_pos: np.ndarray,
    ee_prev: np.ndarray,
    goal: np.ndarray,
    heights: np.ndarray,
    ee_mask: np.ndarray,
    goal_mask: np.ndarray,
    config: EnvConfig,
) -> dict[str, np.ndarray]:
    """Batched observation dict.

    Parameters
    ----------
    ee_pos, ee_prev : numpy.ndarray
        ``(B, 3)`` current and previous end-effector positions [m].
    goal, heights : numpy.ndarray
        ``(B, H, W)`` goal and observed heights [m].
    ee_mask, goal_mask : numpy.ndarray
        ``(B, H, W)`` bool footprint and goal area.
    config : EnvConfig
        Scales.

    Returns
    -------
    dict
        float32 arrays ``ee_pos``/``ee_pos_prev`` ``(B, 3)`` and maps ``(B, 1, H, W)``.
    """
    diff = np.clip((goal - heights) * (1000.0 / config.height_diff_scale_mm), -1.0, 1.0)
    return {
        "ee_pos": np.clip(normalise_position(ee_pos, config), -1, 1).astype(np.float32),
        "ee_pos_prev": np.clip(normalise_position(ee_prev, config), -1, 1).astype(np.float32),
        "height_diff": diff[:, None].astype(np.float32),
        "ee_mask": ee_mask[:, None].astype(np.float32),
        "goal_mask": goal_mask[:, None].astype(np.float32),
    }
