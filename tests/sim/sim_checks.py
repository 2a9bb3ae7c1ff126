"""Checks shared by the simulator tests, in plain NumPy (independent of the kernels)."""

from __future__ import annotations

import numpy as np
from sand_probes import random_tool_walk

from sandshape.sim import SandConfig, SandSim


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


def sub_slope_excess(sim: SandSim, box: int = 0) -> float:
    """``slope_excess`` of box ``box`` on the sub-cell grid the simulator computes on, over the
    sub-cells the tool does not hold (cells partly under the tool may be cut steeper)."""
    state = sim.get_state()
    grid = sim.config.computing_grid()
    return slope_excess(state.sub_heights[box], grid, state.obstacle[box])


def random_walk(rng: np.random.Generator, batch: int, steps: int, config: SandConfig) -> np.ndarray:
    """The tests' walk: the tool may leave the box by 2 cm and dip 1 cm below the floor."""
    return random_tool_walk(rng, batch, steps, config, margin=0.02, z_min=-0.01)
