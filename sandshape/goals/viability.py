"""Viability of goals: slopes at most the angle of repose, and the benchmark's goal rules.

A pit dug in sand has walls at the angle of repose, so a goal with steeper neighbour steps
cannot be held by the sand. ``make_viable`` raises a goal by the least amount that makes it
hold: ``h'(i) = max_j (h(j) - s * d(i, j))`` where ``d`` is the 8-neighbour path length with
orthogonal step ``c`` and diagonal step ``sqrt(2) c``, and ``s = tan(theta)``. The raised
walls slope inward from the rim.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from sandshape.goals.rules import (  # noqa: F401  (MAX_GOAL_* re-exported)
    GOAL_MASK_TOL,
    MAX_GOAL_DEPTH,
    MAX_GOAL_EXTENT,
    MAX_SHIFT,
    PLACEMENT_WINDOW,
    goal_mask,
    window_bounds,
)
from sandshape.sim.config import SandConfig

#: Step excess over the repose limit that still counts as viable [m] (float rounding).
VIABILITY_TOL = 1e-9

# (row offset, col offset, diagonal?) of the four neighbour pairs; each pair is checked once.
_PAIRS = ((1, 0, False), (0, 1, False), (1, 1, True), (1, -1, True))


class NotViableWarning(UserWarning):
    """A goal has neighbour slopes steeper than the angle of repose."""


def _pair_views(h: np.ndarray, dy: int, dx: int) -> tuple[np.ndarray, np.ndarray]:
    """Views ``(a, b)`` of ``h`` such that ``b`` is the ``(dy, dx)`` neighbour of ``a``."""
    rows, cols = h.shape[-2:]
    ra, rb = slice(0, rows - dy), slice(dy, rows)
    if dx >= 0:
        ca, cb = slice(0, cols - dx), slice(dx, cols)
    else:
        ca, cb = slice(-dx, cols), slice(0, cols + dx)
    return h[..., ra, ca], h[..., rb, cb]


def make_viable(heights: np.ndarray, config: SandConfig | None = None) -> np.ndarray:
    """The smallest raise of ``heights`` whose neighbour steps respect the angle of repose.

    Computes ``h'(i) = max_j (h(j) - s * d(i, j))`` exactly by max-plus propagation over the
    8-neighbourhood until nothing changes (at most ``max(H, W)`` sweeps of whole-array ops).

    Parameters
    ----------
    heights : ndarray, shape (..., H, W)
        Heights above the floor [m].
    config : SandConfig, optional
        Supplies ``max_step_orthogonal`` and ``max_step_diagonal`` [m]; default ``SandConfig()``.

    Returns
    -------
    ndarray, shape (..., H, W)
        Viable heights [m], ``>= heights`` everywhere and never above ``heights.max()``.
    """
    config = config or SandConfig()
    steps = {False: config.max_step_orthogonal, True: config.max_step_diagonal}
    h = np.array(heights, dtype=np.float64, copy=True)
    rows, cols = h.shape[-2:]
    # A max-plus shortest path uses at most max(H, W) neighbour moves, so this many sweeps
    # reach the fixed point; the early exit usually stops far sooner.
    for _ in range(max(rows, cols) + 1):
        before = h.copy()
        for dy, dx, diagonal in _PAIRS:
            a, b = _pair_views(h, dy, dx)
            step = steps[diagonal]
            np.maximum(a, b - step, out=a)
            np.maximum(b, a - step, out=b)
        if np.array_equal(before, h):
            break
    return h


def step_excess(heights: np.ndarray, config: SandConfig | None = None) -> list[np.ndarray]:
    """Per neighbour pair, how far ``|h(i) - h(j)|`` exceeds its allowed step [m] (<= 0: ok).

    Returns one array per pair direction (down, right, down-right, down-left), each of shape
    ``(..., H - dy, W - |dx|)``.
    """
    config = config or SandConfig()
    h = np.asarray(heights, dtype=np.float64)
    out = []
    for dy, dx, diagonal in _PAIRS:
        a, b = _pair_views(h, dy, dx)
        step = config.max_step_diagonal if diagonal else config.max_step_orthogonal
        out.append(np.abs(a - b) - step)
    return out


def is_viable(heights: np.ndarray, config: SandConfig | None = None) -> bool:
    """Whether no neighbour step is steeper than the angle of repose (within ``VIABILITY_TOL``)."""
    return all(bool((e <= VIABILITY_TOL).all()) for e in step_excess(heights, config))


@dataclass(frozen=True)
class ViabilityReport:
    """How far a height map is from viable.

    Attributes
    ----------
    viable : bool
        No neighbour step exceeds the repose limit (within ``VIABILITY_TOL``).
    max_excess : float
        Largest step over the allowed one [m] (0 when viable).
    violating_pairs : int
        Number of neighbour pairs (4- and diagonal) over the limit.
    fill_volume : float
        Sand volume ``make_viable`` would add to make it viable [m^3].
    max_raise : float
        Largest height change ``make_viable`` would make [m].
    """

    viable: bool
    max_excess: float
    violating_pairs: int
    fill_volume: float
    max_raise: float

    def summary(self) -> str:
        """One line for people."""
        if self.viable:
            return "viable: no neighbour slope is steeper than the angle of repose"
        return (
            f"not viable: {self.violating_pairs} neighbour pairs steeper than the angle of "
            f"repose, worst by {self.max_excess * 1e3:.2f} mm; make_viable would fill "
            f"{self.fill_volume * 1e6:.1f} cm^3 (raise up to {self.max_raise * 1e3:.2f} mm)"
        )


def viability_report(heights: np.ndarray, config: SandConfig | None = None) -> ViabilityReport:
    """Report how far ``heights`` (H, W) is from viable; see ``ViabilityReport``."""
    config = config or SandConfig()
    h = np.asarray(heights, dtype=np.float64)
    excess = step_excess(h, config)
    worst = max(float(e.max()) if e.size else -math.inf for e in excess)
    violating = sum(int((e > VIABILITY_TOL).sum()) for e in excess)
    raised = make_viable(h, config) - h
    return ViabilityReport(
        viable=violating == 0,
        max_excess=max(worst, 0.0) if violating else 0.0,
        violating_pairs=violating,
        fill_volume=float(raised.sum()) * config.cell_size**2,
        max_raise=float(raised.max()) if raised.size else 0.0,
    )


def warn_if_not_viable(heights: np.ndarray, config: SandConfig, source: str) -> None:
    """Warn (``NotViableWarning``) when any height map in ``heights`` (..., H, W) is not viable."""
    h = np.asarray(heights, dtype=np.float64).reshape(-1, *np.shape(heights)[-2:])
    bad = np.zeros(h.shape[0], dtype=bool)
    for e in step_excess(h, config):
        bad |= (e > VIABILITY_TOL).any(axis=(1, 2))
    if bad.any():
        if h.shape[0] == 1:
            message = viability_report(h[0], config).summary()
        else:
            message = f"{int(bad.sum())} of {h.shape[0]} goals are not viable"
        warnings.warn(
            f"{source}: {message}; sandshape.goals.make_viable fixes it",
            NotViableWarning,
            stacklevel=3,
        )


def is_single_stroke(
    mask: np.ndarray,
    cell_size: float,
    tool_size: tuple[float, float] = (0.02, 0.02),
    n_angles: int = 720,
) -> bool:
    """Whether one straight stroke of the axis-aligned tool could cover the whole mask.

    A tool swept along direction ``u`` covers the cells whose centres lie in a band whose
    width along the normal ``n`` is the footprint's extent ``tx |n_x| + ty |n_y|``. The mask
    is a single stroke when, for some direction, the span of its cell centres along ``n`` is
    below that width.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
    cell_size : float
        [m]
    tool_size : (float, float)
        ``(x, y)`` footprint of the tool [m].
    n_angles : int
        Directions sampled over ``[0, pi)``.
    """
    rows, cols = np.nonzero(mask)
    if rows.size == 0:
        return True
    points = np.stack([cols, rows], axis=1).astype(np.float64) * cell_size  # (x, y)
    phi = np.linspace(0.0, np.pi, n_angles, endpoint=False)
    normals = np.stack([np.cos(phi), np.sin(phi)])  # (2, A)
    proj = points @ normals
    span = proj.max(axis=0) - proj.min(axis=0)
    width = tool_size[0] * np.abs(normals[0]) + tool_size[1] * np.abs(normals[1])
    return bool((span < width - 1e-12).any())


def goal_rule_violations(
    heights: np.ndarray,
    config: SandConfig | None = None,
    window: int = PLACEMENT_WINDOW,
    max_shift: int = MAX_SHIFT,
    tol: float = GOAL_MASK_TOL,
) -> list[str]:
    """The benchmark rules that a goal (H, W) breaks; empty when it passes all.

    Rules: a non-empty mask, viable slopes, mask bounding box within ``MAX_GOAL_EXTENT`` per
    side, depth at most ``MAX_GOAL_DEPTH``, not one straight tool stroke, and the mask inside
    the central ``window`` with room for a ``+-max_shift`` placement.
    """
    config = config or SandConfig()
    h = np.asarray(heights, dtype=np.float64)
    mask = goal_mask(h, config.h0, tol)
    if not mask.any():
        return ["no cell is below h0 (empty goal)"]
    problems = []
    if not is_viable(h, config):
        problems.append(viability_report(h, config).summary())
    r_any, c_any = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    extent = (max(r_any[-1] - r_any[0], c_any[-1] - c_any[0]) + 1) * config.cell_size
    if extent > MAX_GOAL_EXTENT + 1e-9:
        problems.append(
            f"goal extends over {extent * 1e3:.0f} mm, more than {MAX_GOAL_EXTENT * 1e3:.0f} mm"
        )
    depth = config.h0 - float(h.min())
    if depth > MAX_GOAL_DEPTH + 1e-9:
        problems.append(
            f"goal is {depth * 1e3:.1f} mm deep, more than {MAX_GOAL_DEPTH * 1e3:.0f} mm"
        )
    if is_single_stroke(mask, config.cell_size, config.tool_size):
        problems.append("goal can be made by one straight stroke of the tool")
    rows, cols = h.shape
    lo_r, hi_r, lo_c, hi_c = window_bounds(rows, cols, window, max_shift)
    if r_any[0] < lo_r or r_any[-1] >= hi_r or c_any[0] < lo_c or c_any[-1] >= hi_c:
        problems.append(
            f"goal mask (rows {r_any[0]}-{r_any[-1]}, cols {c_any[0]}-{c_any[-1]}) leaves the "
            f"central {window} x {window} window under a +-{max_shift} cell shift"
        )
    return problems
