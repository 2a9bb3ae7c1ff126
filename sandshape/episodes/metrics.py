"""The paper's metrics (Height Diff, Changed, Execution), on batches of final height maps, and
the one table of every per-episode value (name, label, unit, direction) that reports, curves,
CSV columns and training logs read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from sandshape.env.rewards import shaping_distance
from sandshape.goals import GOAL_MASK_TOL

if TYPE_CHECKING:
    from sandshape.episodes.run import Rollout
    from sandshape.episodes.strategy import EpisodeBatch


@dataclass(frozen=True)
class Metric:
    """One per-episode value.

    Attributes
    ----------
    name : str
        Key in result dictionaries, JSON and CSV columns (e.g. ``height_diff_mm``).
    label : str
        What tables and plots call it (e.g. ``Height Diff``).
    unit : str
        Its unit as printed (``mm``, ``%``, ``steps``).
    direction : {"lower", "higher"}
        Which way is better.
    paper : bool
        One of the paper's three metrics, tested and plotted for every method.
    """

    name: str
    label: str
    unit: str
    direction: Literal["lower", "higher"] = "lower"
    paper: bool = False

    @property
    def heading(self) -> str:
        """``label [unit]``, as table columns and plot axes show it."""
        return f"{self.label} [{self.unit}]"

    def better(self, a: float, b: float) -> bool:
        """Whether value ``a`` is strictly better than ``b``."""
        return a < b if self.direction == "lower" else a > b


METRICS: dict[str, Metric] = {
    metric.name: metric
    for metric in (
        Metric("height_diff_mm", "Height Diff", "mm", "lower", paper=True),
        Metric("changed_pct", "Changed", "%", "higher", paper=True),
        Metric("execution_steps", "Execution", "steps", "lower", paper=True),
        Metric("changed_1mm_pct", "Changed (1 mm)", "%", "higher"),
        Metric("steps", "Episode length", "steps", "lower"),
        Metric("d_hat_mm", "Shaping distance", "mm", "lower"),
        Metric("tracking_error_mm", "Tracking error", "mm", "lower"),
    )
}
"""Every per-episode value an episode yields (:func:`episode_metrics`), by name."""

PAPER_METRICS: tuple[str, ...] = tuple(name for name, m in METRICS.items() if m.paper)
"""Names of the paper's metrics, in the paper's order."""

CHANGED_TOL = GOAL_MASK_TOL
"""A goal cell counts as changed when it differs from the flat bed by more than this [m].

The same small tolerance that defines the goal mask: a cell is "changed" exactly when it
would count as part of a goal area.
"""

COARSE_CHANGED_TOL = 1e-3
"""A stricter 1 mm tolerance, reported beside Changed for comparison [m]."""

SAND_EXIT_STEPS = 3
"""Consecutive steps out of the sand that end the execution."""


def height_diff_mm(goal: np.ndarray, final: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Height Diff: mean over goal-area cells of ``|h_g - h_c|`` [mm], ``(B,)``.

    ``goal``, ``final`` ``(B, H, W)`` [m]; ``mask`` ``(B, H, W)`` bool.
    """
    total = np.where(mask, np.abs(goal - final), 0.0).sum(axis=(1, 2))
    return total / np.maximum(mask.sum(axis=(1, 2)), 1) * 1000.0


def changed_percent(
    final: np.ndarray, mask: np.ndarray, h0: float | np.ndarray, tol: float = CHANGED_TOL
) -> np.ndarray:
    """Changed: share of goal-area cells with ``|h_c - h0| > tol`` [%], ``(B,)``.

    ``h0`` is the flat bed's height [m] or the start heights ``(B, H, W)`` of a perturbed bed.
    """
    changed = (np.abs(final - h0) > tol) & mask
    return changed.sum(axis=(1, 2)) / np.maximum(mask.sum(axis=(1, 2)), 1) * 100.0


def execution_steps(
    in_sand: np.ndarray, lengths: np.ndarray | None = None, exit_steps: int = SAND_EXIT_STEPS
) -> np.ndarray:
    """Execution: steps until the tool has left the sand for ``exit_steps`` consecutive steps.

    Counted to the last step in the sand before that exit (1-based); the first time in the sand
    starts the count, so an approach from above does not end it. An episode that never leaves
    counts to its last step in the sand; one never in the sand counts 0.

    Parameters
    ----------
    in_sand : numpy.ndarray
        ``(B, T)`` bool, whether the tool was in the sand after each step.
    lengths : numpy.ndarray, optional
        ``(B,)`` episode lengths; steps past them are ignored.
    exit_steps : int
        Consecutive out-of-sand steps that count as leaving.

    Returns
    -------
    numpy.ndarray
        ``(B,)`` int steps.
    """
    in_sand = np.asarray(in_sand, dtype=bool)
    horizon = in_sand.shape[1]
    if lengths is not None:
        in_sand = in_sand & (np.arange(horizon)[None] < np.asarray(lengths)[:, None])
    steps = np.arange(1, horizon + 1)[None]
    entered = np.cumsum(in_sand, axis=1) > 0
    # out-of-sand run length ending at each step, reset by every step in the sand
    run_start = np.maximum.accumulate(np.where(in_sand, steps, 0), axis=1)
    run_length = np.where(in_sand, 0, steps - run_start)
    exited = entered & (run_length >= exit_steps)
    first_exit = np.where(exited.any(axis=1), exited.argmax(axis=1), horizon)
    before_exit = in_sand & (np.arange(horizon)[None] < first_exit[:, None])
    last_in = np.where(before_exit, steps, 0).max(axis=1)
    return last_in.astype(np.int64)


def episode_metrics(batch: EpisodeBatch, result: Rollout) -> dict[str, np.ndarray]:
    """Every value of :data:`METRICS` for each episode of a finished rollout, ``(B,)`` each."""
    h0 = batch.config.sand.h0
    return {
        "height_diff_mm": height_diff_mm(batch.goals, result.final, batch.goal_masks),
        # changed from the start bed (flat at h0 unless the bed is perturbed)
        "changed_pct": changed_percent(result.final, batch.goal_masks, result.start),
        "changed_1mm_pct": changed_percent(
            result.final, batch.goal_masks, result.start, COARSE_CHANGED_TOL
        ),
        "execution_steps": execution_steps(result.in_sand, result.horizon),
        "steps": result.horizon,
        "d_hat_mm": shaping_distance(batch.goals, result.final, h0),
        "tracking_error_mm": result.tracking_error * 1000.0,
    }
