"""PNG previews of goals (matplotlib, imported only when a preview is drawn)."""

from __future__ import annotations

import math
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sandshape.atomic import figure_format, save_figure

    figure_format(path)  # refuse an unwritable suffix before drawing
    idx = gallery_indices(goals, max_goals)
    n = len(idx)
    ncols = min(4, n)
    nrows = math.ceil(n / ncols)
    heights_mm = goals.heights[idx] * 1e3
    vmin, vmax = float(heights_mm.min()), goals.h0 * 1e3
    fig, axes = plt.subplots(nrows, ncols, figsize=(3 * ncols + 1, 3 * nrows), squeeze=False)
    rows, cols = goals.shape
    extent = (0, cols * goals.cell_size * 1e3, rows * goals.cell_size * 1e3, 0)
    image = None
    for ax, k, h in zip(axes.flat, idx, heights_mm, strict=False):
        image = ax.imshow(h, vmin=vmin, vmax=vmax, cmap="viridis", extent=extent)
        goal = goals[int(k)]
        ax.set_title(
            f"#{k} {goal.family}: {goal.depth * 1e3:.1f} mm, {goal.area * 1e4:.0f} cm²", fontsize=9
        )
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_ylabel("y [mm]", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    if image is not None:
        fig.colorbar(image, ax=axes, shrink=0.8, label="height above floor [mm]")
    try:
        return save_figure(fig, path, dpi=80)
    finally:
        plt.close(fig)
