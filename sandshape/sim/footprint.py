"""The tool footprint on the grid: one definition for the simulator, observations and planners."""

from __future__ import annotations

import numpy as np

from sandshape.sim import kernels
from sandshape.sim.config import SandConfig


def footprint_slices(x: float, y: float, config: SandConfig) -> tuple[slice, slice]:
    """Rows and columns of the cells at least half under a tool centred at ``(x, y)`` [m].

    A cell is in the footprint when at least half of its width lies under the tool's x extent
    and at least half of its depth under its y extent (so a 2 cm tool on 1 cm cells covers
    2 x 2 cells, 3 x 3 when it is centred on a cell). Clipped to the box; empty slices when the
    tool is outside it or narrower than half a cell. This is ``SandSim.tool_mask()``.
    """
    rows, cols = config.grid_shape
    i0, i1, j0, j1 = kernels.mask_rect(
        float(x), float(y), float(config.tool_size[0]), float(config.tool_size[1]),
        float(config.cell_size), int(rows), int(cols),
    )  # fmt: skip
    return slice(i0, i1), slice(j0, j1)


def footprint_mask(x: float, y: float, config: SandConfig) -> np.ndarray:
    """``(H, W)`` bool map of :func:`footprint_slices`."""
    mask = np.zeros(config.grid_shape, dtype=bool)
    mask[footprint_slices(x, y, config)] = True
    return mask


def coverage(x: float, y: float, config: SandConfig) -> np.ndarray:
    """``(H, W)`` fraction of each cell's area under a tool centred at ``(x, y)`` [m].

    The simulator displaces sand in proportion to it; its sum times ``cell_size**2`` is the
    tool's area inside the box.
    """
    rows, cols = config.grid_shape
    c = config.cell_size
    half_x, half_y = config.tool_size[0] / 2, config.tool_size[1] / 2
    edges_x = np.arange(cols + 1) * c
    edges_y = np.arange(rows + 1) * c
    fx = np.clip(np.minimum(x + half_x, edges_x[1:]) - np.maximum(x - half_x, edges_x[:-1]), 0, c)
    fy = np.clip(np.minimum(y + half_y, edges_y[1:]) - np.maximum(y - half_y, edges_y[:-1]), 0, c)
    return np.outer(fy, fx) / c**2
