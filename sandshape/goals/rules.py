"""The rules every goal follows: families, goal-area tolerance, placement window and shift,
size and depth limits, and the goal mask. A leaf module: it imports nothing of sandshape, so
every other goals module can build on it without import circles."""

from __future__ import annotations

import numpy as np

#: Cells deeper than ``h0`` by more than this belong to the goal area [m].
GOAL_MASK_TOL = 1e-4

#: Families a goal can come from; "user" marks a goal loaded from a plain height map.
FAMILIES = ("rectangle", "l", "polygon", "fresco", "user")

#: Side of the central window that every placed goal mask must stay inside [cells].
PLACEMENT_WINDOW = 26

#: Largest placement shift per axis [cells].
MAX_SHIFT = 3


def goal_mask(heights: np.ndarray, h0: float, tol: float = GOAL_MASK_TOL) -> np.ndarray:
    """Cells of the goal area: below the flat bed by more than ``tol``.

    Parameters
    ----------
    heights : ndarray, shape (..., H, W)
        Heights above the floor [m].
    h0 : float
        Height of the flat bed [m].
    tol : float
        Depth a cell needs to count as part of the goal [m].

    Returns
    -------
    ndarray of bool, shape (..., H, W)
    """
    return np.asarray(heights) < h0 - tol


#: Largest side of a goal mask's bounding box [m]: the goal area lies within 10 x 10 cm.
MAX_GOAL_EXTENT = 0.10

#: Largest goal depth below the flat bed [m].
MAX_GOAL_DEPTH = 0.03


def window_bounds(rows: int, cols: int, window: int, margin: int = 0) -> tuple[int, int, int, int]:
    """``(r0, r1, c0, c1)``: the cells a goal may occupy to stay inside the central ``window`` x
    ``window`` cells of a ``rows`` x ``cols`` grid under any placement shift of up to
    ``margin`` cells (``margin=0``: the window itself). Rows ``r0 <= r < r1``, same for cols."""
    r0 = (rows - window) // 2 + margin
    c0 = (cols - window) // 2 + margin
    return r0, r0 + window - 2 * margin, c0, c0 + window - 2 * margin
