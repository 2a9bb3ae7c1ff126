"""The paper's metrics, re-exported from :mod:`sandshape.episodes.metrics` where they live."""

from sandshape.episodes.metrics import (
    CHANGED_TOL,
    COARSE_CHANGED_TOL,
    METRICS,
    SAND_EXIT_STEPS,
    changed_percent,
    execution_steps,
    height_diff_mm,
    sand_reentries,
    steps_to_first_exit,
)

__all__ = [
    "CHANGED_TOL",
    "COARSE_CHANGED_TOL",
    "METRICS",
    "SAND_EXIT_STEPS",
    "changed_percent",
    "execution_steps",
    "height_diff_mm",
    "sand_reentries",
    "steps_to_first_exit",
]
