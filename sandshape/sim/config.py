"""Configuration of the granular simulator: grid, sand and tool."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sandshape.errors import ConfigError


@dataclass(frozen=True)
class SandConfig:
    """Geometry and material of one sand box.

    The grid is cell-centred: cell ``(i, j)`` (row ``i`` = y, column ``j`` = x) has its centre at
    ``x = (j + 1/2) * cell_size``, ``y = (i + 1/2) * cell_size`` from the box corner. Heights are
    metres above the box floor.

    Parameters
    ----------
    grid_shape : tuple of int
        ``(rows, cols)`` = ``(H, W)`` cells.
    cell_size : float
        Edge of one square cell [m].
    h0 : float
        Height of the initial flat bed [m].
    max_height : float
        Largest height the box can hold [m].
    repose_angle_deg : float
        Angle of repose [deg]; steeper neighbour slopes are unstable.
    tool_size : tuple of float
        ``(x, y)`` extent of the end-effector's footprint [m].
    relax_tol : float
        Height excess above the stable difference that still counts as stable [m].
    relax_max_iter : int
        Cap on relaxation iterations per settling.
    sweep_step : float
        Longest sub-step of a swept tool move [m]; at most half a cell.

    Raises
    ------
    ConfigError
        If a value is impossible (a ``ValueError`` subclass).
    """

    grid_shape: tuple[int, int] = (32, 32)
    cell_size: float = 0.01
    h0: float = 0.06
    max_height: float = 0.20
    repose_angle_deg: float = 30.0
    tool_size: tuple[float, float] = (0.02, 0.02)
    relax_tol: float = 1e-7
    relax_max_iter: int = 2000
    sweep_step: float = 0.005

    def __post_init__(self) -> None:
        rows, cols = self.grid_shape
        checks = [
            (
                int(rows) == rows and int(cols) == cols and rows >= 3 and cols >= 3,
                f"grid_shape must be two integers >= 3, got {self.grid_shape}",
            ),
            (
                self.cell_size > 0 and math.isfinite(self.cell_size),
                f"cell_size must be a positive length in metres, got {self.cell_size}",
            ),
            (
                0 <= self.h0 < self.max_height,
                f"need 0 <= h0 < max_height, got h0={self.h0}, max_height={self.max_height}",
            ),
            (math.isfinite(self.max_height), f"max_height must be finite, got {self.max_height}"),
            (
                0 < self.repose_angle_deg < 90,
                f"repose_angle_deg must lie in (0, 90), got {self.repose_angle_deg}",
            ),
            (
                len(self.tool_size) == 2 and all(0 < s < math.inf for s in self.tool_size),
                f"tool_size must be two positive lengths in metres, got {self.tool_size}",
            ),
            (self.relax_tol >= 0, f"relax_tol must be >= 0, got {self.relax_tol}"),
            (
                int(self.relax_max_iter) == self.relax_max_iter and self.relax_max_iter >= 1,
                f"relax_max_iter must be a positive integer, got {self.relax_max_iter}",
            ),
            (
                0 < self.sweep_step <= self.cell_size / 2,
                f"sweep_step must lie in (0, cell_size / 2 = {self.cell_size / 2}], "
                f"got {self.sweep_step}",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)

    @property
    def repose_slope(self) -> float:
        """``tan`` of the angle of repose (dimensionless)."""
        return math.tan(math.radians(self.repose_angle_deg))

    @property
    def max_step_orthogonal(self) -> float:
        """Largest stable height difference between 4-neighbours [m]."""
        return self.cell_size * self.repose_slope

    @property
    def max_step_diagonal(self) -> float:
        """Largest stable height difference between diagonal neighbours [m]."""
        return math.sqrt(2.0) * self.cell_size * self.repose_slope

    @property
    def box_size(self) -> tuple[float, float]:
        """``(x, y)`` extent of the box [m]."""
        return self.grid_shape[1] * self.cell_size, self.grid_shape[0] * self.cell_size
