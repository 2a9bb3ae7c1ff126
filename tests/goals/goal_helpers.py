"""Height maps shared by the goal tests."""

from __future__ import annotations

import numpy as np

from sandshape.sim import SandConfig


def pit(config: SandConfig, rows: slice, cols: slice, depth: float) -> np.ndarray:
    """A flat bed with a rectangular pit of ``depth`` [m] (not made viable)."""
    heights = np.full(config.grid_shape, config.h0)
    heights[rows, cols] = config.h0 - depth
    return heights
