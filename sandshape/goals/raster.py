"""Drawing shapes on the cell-centred grid: cell-centre coordinates, random star polygons and
polygon rasterisation. A leaf module shared by the shape and fresco generators."""

from __future__ import annotations

import numpy as np
from skimage.draw import polygon2mask

from sandshape.sim.config import SandConfig


def cell_centres_mm(config: SandConfig, rng: np.random.Generator | None) -> tuple[np.ndarray, ...]:
    """Cell-centre coordinates relative to the (jittered) shape centre [mm].

    Returns ``(x, y, offset)`` with ``x``, ``y`` of shape (H, W) and ``offset = (ox, oy)`` the
    shape centre's sub-cell offset from the grid centre [mm] (zeros without ``rng``).
    """
    rows, cols = config.grid_shape
    c = config.cell_size * 1e3
    offset = rng.uniform(-c / 2, c / 2, size=2) if rng is not None else np.zeros(2)
    x = (np.arange(cols) + 0.5) * c - cols * c / 2 - offset[0]
    y = (np.arange(rows) + 0.5) * c - rows * c / 2 - offset[1]
    xx, yy = np.meshgrid(x, y)
    return xx, yy, offset


def random_star_polygon(rng: np.random.Generator, n_vertices: int) -> np.ndarray:
    """A random simple polygon, star-shaped about the origin, as (n, 2) ``(x, y)`` vertices.

    Angles are one jittered draw per sector of ``2 pi / n``, so consecutive vertices are less
    than ``pi`` apart and the origin sees every edge: scaling about it nests the copy inside.
    """
    angles = 2 * np.pi * (np.arange(n_vertices) + rng.uniform(0.0, 1.0, n_vertices)) / n_vertices
    radii = rng.uniform(0.4, 1.0, n_vertices)
    return np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)


def rasterise_polygon(
    vertices_mm: np.ndarray, config: SandConfig, offset_mm: np.ndarray
) -> np.ndarray:
    """Cells whose centres lie inside a polygon given in mm around the (offset) grid centre.

    Returns a bool (H, W) mask (scikit-image's ``polygon2mask`` on cell indices).
    """
    rows, cols = config.grid_shape
    c = config.cell_size * 1e3
    col = (vertices_mm[:, 0] + offset_mm[0] + cols * c / 2) / c - 0.5
    row = (vertices_mm[:, 1] + offset_mm[1] + rows * c / 2) / c - 0.5
    return polygon2mask((rows, cols), np.stack([row, col], axis=1))
