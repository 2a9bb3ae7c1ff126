"""The sand box a goal set belongs to: its ``SandConfig``, and the check that they match."""

from __future__ import annotations

import math
from typing import Any

from sandshape.errors import ConfigError
from sandshape.sim.config import SandConfig


def sand_config_for(goals: Any, **overrides: Any) -> SandConfig:
    """The default ``SandConfig`` with the grid, cell size and ``h0`` of ``goals``.

    Parameters
    ----------
    goals : Goal or GoalSet
        Anything with ``shape`` ``(H, W)``, ``cell_size`` and ``h0`` [m].
    **overrides
        Further ``SandConfig`` fields (repose angle, tool size, ...).
    """
    return SandConfig(
        grid_shape=tuple(int(n) for n in goals.shape),
        cell_size=float(goals.cell_size),
        h0=float(goals.h0),
        **overrides,
    )


def check_goals_fit(goals: Any, sand: SandConfig) -> None:
    """Raise one ConfigError naming every mismatch of grid, cell size and ``h0``.

    A mismatch would otherwise surface as a NumPy broadcast error (grid) or, worse, as a
    silently empty goal area (an ``h0`` above the goals' flat bed).
    """
    problems = []
    if tuple(goals.shape) != tuple(sand.grid_shape):
        problems.append(
            f"grid {goals.shape[0]} x {goals.shape[1]} cells vs {sand.grid_shape[0]} x "
            f"{sand.grid_shape[1]}"
        )
    if not math.isclose(goals.cell_size, sand.cell_size, rel_tol=1e-9):
        problems.append(f"cell size {goals.cell_size * 100:g} cm vs {sand.cell_size * 100:g} cm")
    if not math.isclose(goals.h0, sand.h0, rel_tol=1e-9, abs_tol=1e-12):
        problems.append(f"h0 {goals.h0 * 100:g} cm vs {sand.h0 * 100:g} cm")
    if problems:
        raise ConfigError(
            "the goals do not fit the sand box (goals vs SandConfig): "
            + "; ".join(problems)
            + "; build the config with sandshape.goals.sand_config_for(goals)"
        )
