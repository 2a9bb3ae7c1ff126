"""Checks shared by the simulator tests, in plain NumPy (independent of the kernels)."""

from __future__ import annotations

import numpy as np

from sandshape.sim import SandConfig


def slope_excess(
    heights: np.ndarray, config: SandConfig, ignore: np.ndarray | None = None
) -> float:
    """Largest amount [m] by which any 4- or 8-neighbour pair of one box exceeds its stable
    difference, over pairs with neither cell in ``ignore``; 0 when every pair is stable."""
    h = np.asarray(heights, dtype=np.float64)
    free = np.ones(h.shape, dtype=bool) if ignore is None else ~np.asarray(ignore)
    worst = 0.0
    for di, dj, limit in (
        (0, 1, config.max_step_orthogonal),
        (1, 0, config.max_step_orthogonal),
        (1, 1, config.max_step_diagonal),
        (1, -1, config.max_step_diagonal),
    ):
        rows, cols = h.shape
        a = (slice(0, rows - di), slice(max(0, -dj), cols - max(0, dj)))
        b = (slice(di, rows), slice(max(0, dj), cols - max(0, -dj)))
        both = free[a] & free[b]
        diff = np.abs(h[a] - h[b])[both]
        if diff.size:
            worst = max(worst, float(diff.max() - limit))
    return max(worst, 0.0)


def random_walk(rng: np.random.Generator, batch: int, steps: int, config: SandConfig) -> np.ndarray:
    """``(steps, batch, 3)`` tool positions [m]: start 2 cm above the sand over the central
    area, then uniform increments of up to 4 cm per axis, clipped like an environment would."""
    width, depth = config.box_size
    pos = np.column_stack(
        [
            rng.uniform(0.2 * width, 0.8 * width, batch),
            rng.uniform(0.2 * depth, 0.8 * depth, batch),
            np.full(batch, config.h0 + 0.02),
        ]
    )
    out = np.empty((steps, batch, 3))
    for k in range(steps):
        out[k] = pos
        pos = pos + rng.uniform(-0.04, 0.04, (batch, 3))
        pos[:, 0] = np.clip(pos[:, 0], -0.02, width + 0.02)
        pos[:, 1] = np.clip(pos[:, 1], -0.02, depth + 0.02)
        pos[:, 2] = np.clip(pos[:, 2], -0.01, config.h0 + 0.07)
    return out
