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


def footprint_shape(config: SandConfig) -> tuple[int, int]:
    """The tool's size in whole cells ``(rows, cols)``, at least one each: the window a planner
    aims the footprint with (the footprint itself spans one cell more on a tie)."""
    return (
        max(round(config.tool_size[1] / config.cell_size), 1),
        max(round(config.tool_size[0] / config.cell_size), 1),
    )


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
    return np.outer(_axis(y - half_y, y + half_y, c, rows), _axis(x - half_x, x + half_x, c, cols))


def _axis(lo: float, hi: float, cell: float, count: int) -> np.ndarray:
    """Fraction of each cell of one axis under ``[lo, hi]``, snapped like the kernels."""
    j = np.arange(count)
    f = (np.minimum(hi, (j + 1) * cell) - np.maximum(lo, j * cell)) / cell
    f[f < kernels.SNAP] = 0.0
    f[f > 1.0 - kernels.SNAP] = 1.0
    return f
