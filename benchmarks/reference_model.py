"""The sand model of the paper's released code, re-implemented in NumPy as a yardstick.

Kreis et al. (Humanoids 2025) released a height-map sand model (after Kim et al. 2019 and
Pavlov & Johnson 2019) that steps one box per control step. ``sim_throughput.py`` times
sandshape's simulator against this re-implementation on the same tool trajectory in the same
process. It keeps the released algorithm and its cost, flaws included, because the point is
a fair speed comparison, not a second simulator:

- heights and lengths in millimetres, grid rows = y, columns = x, a 60 x 30 grid of 10 mm
  cells whose first and last samples lie on the box edges (``linspace``), box-centred frame;
- the tool footprint is the cell rectangle between the cells nearest to the tool's corners;
- displacement: up to 11 passes, each moving the sand above the tool bottom evenly to the
  cells around the footprint, minus those around the previous footprint (the trailing side)
  and minus a frozen boundary ring; it stops when the share per cell falls below 1 mm (small
  penetrations are ignored);
- relaxation: synchronous flows between 8-neighbours at orthogonal spacing (diagonals too),
  ``flow_rate * (slope angle - repose angle)`` in radians, summed over the neighbours,
  converted to degrees and added to the heights in mm (a unit slip of the original), until
  the summed change falls below a threshold; the original has no iteration cap (here a cap
  of ``max_sweeps``, far above what a step needs, only guarantees the benchmark ends);
- a step that would leave a height outside ``[0, max_mm]`` is discarded.

Not part of the library; nothing imports it but the benchmark.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

# the eight neighbour offsets, all weighted as if one cell apart (as released)
NEIGHBOURS = ((-1, 0), (-1, 1), (-1, -1), (1, 0), (1, 1), (1, -1), (0, -1), (0, 1))
EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


class ReferenceSandModel:
    """One sand box of the released model.

    Parameters
    ----------
    rows, cols : int
        Grid shape (60 x 30 as released).
    cell_mm : float
        Cell edge [mm].
    h0_mm : float
        Flat bed height [mm].
    repose_deg : float
        Angle of repose [deg].
    flow_rate : float
        Share of the excess slope angle that flows per sweep.
    threshold : float
        Summed absolute height change [mm] below which a step counts as settled.
    max_mm : float
        Largest valid height [mm].
    tool_half_mm : float
        Half the tool's side [mm] (a 2 cm square tool).
    max_sweeps : int
        Safety cap on relaxation sweeps per step (the released code has none).
    """

    def __init__(
        self,
        rows: int = 60,
        cols: int = 30,
        cell_mm: float = 10.0,
        h0_mm: float = 60.0,
        repose_deg: float = 30.0,
        flow_rate: float = 0.125,
        threshold: float = 1e-3,
        max_mm: float = 200.0,
        tool_half_mm: float = 10.0,
        max_sweeps: int = 100_000,
    ) -> None:
        self.rows, self.cols, self.cell = rows, cols, cell_mm
        self.theta = np.deg2rad(repose_deg)
        self.flow_rate, self.threshold, self.max_mm = flow_rate, threshold, max_mm
        self.tool_half, self.h0, self.max_sweeps = tool_half_mm, h0_mm, max_sweeps
        self.xs = np.linspace(-cols * cell_mm / 2, cols * cell_mm / 2, cols)
        self.ys = np.linspace(-rows * cell_mm / 2, rows * cell_mm / 2, rows)
        self.border = np.zeros((rows, cols), dtype=bool)
        self.border[0, :] = self.border[-1, :] = self.border[:, 0] = self.border[:, -1] = True
        self.reset()

    def reset(self) -> None:
        """Flat bed, no previous footprint."""
        self.h = np.full((self.rows, self.cols), self.h0, dtype=float)
        self.previous: np.ndarray | None = None
        self.sweeps = 0

    def nearest_cell(self, x: float, y: float) -> tuple[int, int]:
        """``(row, col)`` of the sample nearest to ``(x, y)`` [mm]."""
        return int(np.argmin(np.abs(self.ys - y))), int(np.argmin(np.abs(self.xs - x)))

    def tool_grid(self, x: float, y: float, bottom: float) -> np.ndarray:
        """Tool bottom height [mm] on its footprint, NaN elsewhere."""
        r0, c0 = self.nearest_cell(x - self.tool_half, y - self.tool_half)
        r1, c1 = self.nearest_cell(x + self.tool_half, y + self.tool_half)
        grid = np.full((self.rows, self.cols), np.nan)
        grid[r0 : r1 + 1, c0 : c1 + 1] = bottom
        return grid

    def displace(self, h: np.ndarray, tool: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Push the sand above the tool bottom to the cells around it; footprint and heights."""
        footprint = np.zeros_like(h, dtype=bool)
        for _ in range(11):
            overlap = tool - h
            footprint = overlap <= 0.0  # NaN compares False: only the footprint
            around = ndimage.binary_dilation(footprint, structure=EIGHT_CONNECTED)
            behind = np.zeros_like(around)
            if self.previous is not None:
                behind = ndimage.binary_dilation(self.previous, structure=EIGHT_CONNECTED)
            trailing = ndimage.binary_dilation(behind & ~around, structure=EIGHT_CONNECTED)
            receive = around & ~trailing & ~(footprint | self.border)
            push = np.nan_to_num(np.minimum(overlap, 0.0), nan=0.0)
            if push.min() >= 0.0:
                break
            count = receive.sum()
            if count == 0:
                break
            share = -push.sum() / count
            if share < 1.0:
                break
            h = h + push + receive * share
        self.previous = footprint
        return footprint, h

    def relax_sweep(self, h: np.ndarray, occupied: np.ndarray) -> np.ndarray:
        """Height change [mm, as released: degrees] of one synchronous relaxation sweep."""
        occupied = occupied | self.border
        total = np.zeros_like(h)
        for dr, dc in NEIGHBOURS:
            neighbour = np.roll(h, (dr, dc), axis=(0, 1))
            free = ~(np.roll(occupied, (dr, dc), axis=(0, 1)) | occupied)
            slope = -np.arctan((h - neighbour) * free / self.cell)
            flow = np.where(slope < -self.theta, (slope + self.theta) * self.flow_rate, 0.0)
            flow += np.where(slope > self.theta, (slope - self.theta) * self.flow_rate, 0.0)
            total += np.round(flow, 15)
        return np.rad2deg(total / 8.0)

    def step(self, x: float, y: float, bottom: float) -> np.ndarray:
        """Place the tool (centre ``x, y`` and ``bottom`` in mm, box-centred), settle the sand."""
        tool = self.tool_grid(x, y, bottom)
        inside = (
            abs(x) + self.tool_half <= self.cols * self.cell / 2
            and abs(y) + self.tool_half <= self.rows * self.cell / 2
        )
        h = self.h.copy()
        for _ in range(self.max_sweeps):
            if inside:
                occupied, h = self.displace(h, tool)
            else:
                occupied = np.zeros_like(h, dtype=bool)
            change = self.relax_sweep(h, occupied)
            h = h + change
            self.sweeps += 1
            if np.abs(change).sum() < self.threshold:
                break
        if np.all((h >= 0.0) & (h <= self.max_mm)):
            self.h = h
        return self.h
