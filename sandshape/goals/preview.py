"""PNG previews of goals (matplotlib, imported only when a preview is drawn)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sandshape.goals.goal import GoalSet


def gallery_indices(goals: GoalSet, max_goals: int = 16) -> np.ndarray:
    """Up to ``max_goals`` indices, the first goals of each family in turn (round robin)."""
    per_family = [np.flatnonzero(goals.families == f) for f in dict.fromkeys(goals.families)]
    order = [
        idx[k] for k in range(max(len(i) for i in per_family)) for idx in per_family if k < len(idx)
    ]
    return np.asarray(order[:max_goals], dtype=np.int64)


def save_gallery(goals: GoalSet, path: str | Path, max_goals: int = 16) -> Path:
    """Write a grid of goal height maps in mm (above the floor) with one shared colour scale.

    Parameters
    ----------
    goals : GoalSet
    path : str or Path
        PNG to write.
    max_goals : int
        Largest number of goals shown (picked by ``gallery_indices``).
    """
    from sandshape.goals.box import sand_config_for
    from sandshape.viz import plot_gallery

    idx = gallery_indices(goals, max_goals)
    titles = []
    for k in idx:
        goal = goals[int(k)]
        titles.append(f"#{k} {goal.family}: {goal.depth * 1e3:.1f} mm, {goal.area * 1e4:.0f} cm²")
    heights = goals.heights[idx]
    vmin, vmax = float(heights.min()) * 1e3, goals.h0 * 1e3
    return plot_gallery(heights, titles, path, sand_config_for(goals), vmin, vmax)
