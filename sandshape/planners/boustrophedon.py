"""Boustrophedon decomposition of one goal region into cells of parallel sweep bands.

The region is cut into bands of the tool's footprint height (rows). In each band the region
occupies one or more column intervals; consecutive bands' intervals that overlap one-to-one
belong to the same Boustrophedon cell, and every split or merge starts new cells (after
Choset's decomposition, on the grid).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class BoustrophedonCell:
    """Bands of one cell, top to bottom: ``(first_row, first_col, last_col)`` each."""

    bands: list[tuple[int, int, int]] = field(default_factory=list)


def band_starts(rows: np.ndarray, band_height: int, grid_rows: int) -> list[int]:
    """First rows of the bands covering ``rows`` (sorted occupied rows) without a gap.

    The last band is moved up to end on the region's last row, so it overlaps its predecessor
    instead of hanging over the region.
    """
    top, bottom = int(rows[0]), int(rows[-1])
    starts = list(range(top, bottom - band_height + 2, band_height)) or [top]
    if starts[-1] + band_height - 1 < bottom:
        starts.append(bottom - band_height + 1)
    return [min(max(s, 0), grid_rows - band_height) for s in starts]


def intervals(occupied: np.ndarray) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` of True in a 1-D bool array."""
    padded = np.concatenate([[False], occupied, [False]]).astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _overlaps(a: tuple[int, int], b: tuple[int, int]) -> bool:
    return a[0] <= b[1] and b[0] <= a[1]


def decompose(region: np.ndarray, band_height: int) -> list[BoustrophedonCell]:
    """Split a bool region ``(H, W)`` into Boustrophedon cells of ``band_height``-row bands."""
    rows = np.flatnonzero(region.any(axis=1))
    cells: list[BoustrophedonCell] = []
    open_cells: list[tuple[tuple[int, int], BoustrophedonCell]] = []
    for start in band_starts(rows, band_height, region.shape[0]):
        current = intervals(region[start : start + band_height].any(axis=0))
        next_open = []
        for interval in current:
            above = [(prev, cell) for prev, cell in open_cells if _overlaps(prev, interval)]
            one_to_one = (
                len(above) == 1 and sum(_overlaps(above[0][0], other) for other in current) == 1
            )
            cell = above[0][1] if one_to_one else BoustrophedonCell()
            if not one_to_one:
                cells.append(cell)
            cell.bands.append((start, *interval))
            next_open.append((interval, cell))
        open_cells = next_open
    return cells
