"""Reward terms of the shaping environment, vectorised over a batch of boxes.

Distances ``d_hat`` are in millimetres, means over grid cells; the movement distance is in metres,
measured in the one box frame that goals, heights and the end-effector share.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import RewardConfig, ShapingReward

M_TO_MM = 1000.0


def shaping_distance(goal: np.ndarray, heights: np.ndarray, h0: float) -> np.ndarray:
    """``d_hat = mean |h_g - min(h0, h_c)|`` over all cells [mm]; piles above h0 do not count.

    ``goal`` and ``heights`` are ``(B, H, W)`` [m]; returns ``(B,)``.
    """
    return np.abs(goal - np.minimum(heights, h0)).mean(axis=(1, 2)) * M_TO_MM


def outside_distance(goal: np.ndarray, heights: np.ndarray, goal_mask: np.ndarray) -> np.ndarray:
    """``d_hat^o = mean |h_g - h_c|`` over the cells outside the goal area [mm], ``(B,)``."""
    outside = ~goal_mask
    total = np.where(outside, np.abs(goal - heights), 0.0).sum(axis=(1, 2))
    return total / np.maximum(outside.sum(axis=(1, 2)), 1) * M_TO_MM


def distance_to_goal_area(
    ee_pos: np.ndarray, goal: np.ndarray, goal_mask: np.ndarray, cell_size: float
) -> np.ndarray:
    """Euclidean distance [m] from each end-effector ``(B, 3)`` to its nearest goal-area point.

    The goal-area points are the centres ``(x, y, h_g)`` of the goal cells: ``goal`` ``(B, H,
    W)`` [m] and its ``goal_mask``, on cells of ``cell_size`` [m].
    """
    rows, cols = goal.shape[1:]
    xs = (np.arange(cols) + 0.5) * cell_size
    ys = (np.arange(rows) + 0.5) * cell_size
    dx = xs[None, None, :] - ee_pos[:, 0, None, None]
    dy = ys[None, :, None] - ee_pos[:, 1, None, None]
    dz = goal - ee_pos[:, 2, None, None]
    # the nearest by squared distance, one square root per box: the square root is monotone and
    # correctly rounded, so this is the minimum of the norms to the bit
    squared = dx * dx + dy * dy + dz * dz
    return np.sqrt(np.where(goal_mask, squared, np.inf).min(axis=(1, 2)))


def over_goal_area(ee_pos: np.ndarray, goal_mask: np.ndarray, cell_size: float) -> np.ndarray:
    """Whether the end-effector's centre lies over a goal-area cell, ``(B,)`` bool."""
    batch, rows, cols = goal_mask.shape
    col = np.floor(ee_pos[:, 0] / cell_size).astype(int)
    row = np.floor(ee_pos[:, 1] / cell_size).astype(int)
    valid = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    inside = np.zeros(batch, dtype=bool)
    idx = np.flatnonzero(valid)
    inside[idx] = goal_mask[idx, row[idx], col[idx]]
    return inside


def movement_reward(distance: np.ndarray, inside: np.ndarray, alpha_m: float) -> np.ndarray:
    """``r_m = -tanh(alpha_m d_m) + 1[inside]``, ``(B,)``."""
    return -np.tanh(alpha_m * distance) + inside.astype(np.float64)


@dataclass
class RewardState:
    """Per-episode memory of the shaping rewards, ``(B,)`` each [mm]."""

    previous: np.ndarray
    closest: np.ndarray
    furthest_outside: np.ndarray

    @classmethod
    def start(cls, d_hat: np.ndarray, d_out: np.ndarray) -> RewardState:
        return cls(d_hat.copy(), d_hat.copy(), d_out.copy())

    def restart(self, index: np.ndarray, d_hat: np.ndarray, d_out: np.ndarray) -> None:
        """Start the episodes ``index`` afresh from their current distances."""
        self.previous[index] = d_hat
        self.closest[index] = d_hat
        self.furthest_outside[index] = d_out


def shaping_reward(
    config: RewardConfig, state: RewardState, d_hat: np.ndarray, d_out: np.ndarray
) -> np.ndarray:
    """The shaping term ``r_s`` for distances after a step; updates ``state`` in place."""
    if config.shaping is ShapingReward.DELTA:
        reward = config.alpha_c * (state.previous - d_hat)
    else:
        reward = config.alpha_c * np.maximum(
            state.closest - d_hat, 0.0
        ) - config.alpha_f * np.maximum(d_out - state.furthest_outside, 0.0)
    state.previous = d_hat.copy()
    state.closest = np.minimum(state.closest, d_hat)
    state.furthest_outside = np.maximum(state.furthest_outside, d_out)
    return reward
