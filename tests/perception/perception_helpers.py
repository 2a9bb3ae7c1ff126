"""Shared scenes of the perception tests (a module, not conftest: no name clash across dirs)."""

from __future__ import annotations

import numpy as np

from sandshape.sim import SandConfig

SAND = SandConfig()


def pit(depth: float = 0.010, rows=slice(12, 18), cols=slice(13, 19)) -> np.ndarray:
    """``(1, H, W)`` flat bed with a flat-bottomed rectangular pit ``depth`` [m] deep."""
    heights = np.full((1, *SAND.grid_shape), SAND.h0)
    heights[0, rows, cols] -= depth
    return heights


def hidden_fraction(camera, box, sand: SandConfig = SAND, samples: int = 12) -> np.ndarray:
    """``(H, W)`` share of each cell's flat surface (at ``h0``) whose line of sight to the
    camera passes through the axis-aligned ``box`` [x0, y0, z0, x1, y1, z1] (brute force)."""
    rows, cols = sand.grid_shape
    c = sand.cell_size
    offsets = (np.arange(samples) + 0.5) / samples * c
    ys = (np.arange(rows)[:, None] * c + offsets[None, :]).reshape(-1)
    xs = (np.arange(cols)[:, None] * c + offsets[None, :]).reshape(-1)
    gy, gx = np.meshgrid(ys, xs, indexing="ij")
    points = np.stack([gx, gy, np.full_like(gx, sand.h0)], axis=-1).reshape(-1, 3)
    origin = camera.pose.position
    d = points - origin  # segment camera -> point, t in [0, 1]
    lo, hi = np.asarray(box[:3]), np.asarray(box[3:])
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - origin) / d
        tb = (hi - origin) / d
    t0 = np.nanmax(np.minimum(ta, tb), axis=1)
    t1 = np.nanmin(np.maximum(ta, tb), axis=1)
    blocked = (t0 <= t1) & (t1 > 0) & (t0 < 1 - 1e-9)
    blocked = blocked.reshape(rows, samples, cols, samples)
    return blocked.mean(axis=(1, 3))
