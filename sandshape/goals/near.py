"""Near-duplicate goals: two goals that match under a translation and one of the 8 flips and
rotations of the square grid, within a tolerance in L∞.

Equal bytes are not the test that matters: a test goal 0.05 mm from a training goal, or a
training goal turned by 90 degrees, shows a policy nothing new. The distance of goal ``a`` to
goal ``b`` is::

    d(a, b) = min over the 8 symmetries g and every shift s of max over cells |a - g(b) moved by s|

of their height changes from the flat bed (the plane around each goal is flat), in metres.
:data:`RULE_TOL` (1 mm) is the rule; 0.5 and 2 mm are reported beside it.

The search is exact and vectorised. Every goal's changed cells are cut out into one ``C x C``
frame; a lower bound, the L∞ distance of the sorted positive and negative height changes (sorting
is 1-Lipschitz in L∞, and a symmetry and a shift only permute cells), discards most pairs
at once; the remaining pairs are compared under all 8 symmetries and ``(2C - 1)^2`` shifts in
array operations, in the order of their bound, until no bound can beat the nearest found.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.errors import ConfigError
from sandshape.goals.goal import GoalSet

#: A goal whose distance to another is at most this is its near-duplicate [m].
RULE_TOL = 1e-3

#: Tolerances reported beside the rule [m].
REPORT_TOLS = (0.5e-3, 1e-3, 2e-3)

#: Pairs compared per array operation (bounds the memory: about 8 * 2 (2C - 1)^2 C^2 floats
#: each, 10 MB at C = 12).
CHUNK = 16


def _frames(heights: np.ndarray, h0: float, size: int | None = None) -> tuple[np.ndarray, int]:
    """``(frames, C)``: each goal's change from the flat bed cut out at the top-left of a
    ``C x C`` frame of zeros, ``(N, C, C)`` [m]; ``C`` the largest extent, or ``size``."""
    delta = np.asarray(heights, dtype=np.float64) - h0
    changed = delta != 0
    rows, cols = changed.any(axis=2), changed.any(axis=1)
    first_row, first_col = rows.argmax(axis=1), cols.argmax(axis=1)
    extent = np.maximum(
        rows.shape[1] - rows[:, ::-1].argmax(axis=1) - first_row,
        cols.shape[1] - cols[:, ::-1].argmax(axis=1) - first_col,
    )
    extent = np.where(rows.any(axis=1), extent, 0)
    c = max(int(extent.max(initial=1)), 1) if size is None else size
    padded = np.pad(delta, ((0, 0), (0, c), (0, c)))
    r = first_row[:, None, None] + np.arange(c)[None, :, None]
    k = first_col[:, None, None] + np.arange(c)[None, None, :]
    return padded[np.arange(len(delta))[:, None, None], r, k], c


def _extents(frames: np.ndarray) -> np.ndarray:
    """``(N,)`` the side of the smallest top-left square of each frame that holds its changes."""
    changed = frames != 0
    return np.maximum(_last_index(changed.any(axis=2)), _last_index(changed.any(axis=1)))


def _last_index(marks: np.ndarray) -> np.ndarray:
    """``(N,)`` one past the last True of each row of ``marks`` ``(N, C)`` (0 for none)."""
    return np.where(marks.any(axis=1), marks.shape[1] - marks[:, ::-1].argmax(axis=1), 0)


def _symmetries(frames: np.ndarray) -> np.ndarray:
    """The 8 flips and rotations of every frame, each moved back to the frame's top-left,
    ``(N, 8, C, C)``."""
    turned = [np.rot90(frames, k, axes=(1, 2)) for k in range(4)]
    turned += [t[:, :, ::-1] for t in turned]
    c = frames.shape[1]
    return np.stack([_frames(t, 0.0, c)[0] for t in turned], axis=1)


def _sorted_parts(frames: np.ndarray) -> np.ndarray:
    """``(N, 2, C*C)`` the positive and negative changes of each frame, each sorted."""
    flat = frames.reshape(len(frames), -1)
    return np.sort(np.stack([np.maximum(flat, 0), np.maximum(-flat, 0)], axis=1), axis=2)


def _exact(a: np.ndarray, b8: np.ndarray) -> np.ndarray:
    """L∞ distances ``(P,)`` of frames ``a`` ``(P, C, C)`` to their nearest symmetry and shift
    of ``b8`` ``(P, 8, C, C)``.

    For the shift placing ``b``'s frame at offset ``s`` from ``a``'s, the distance is the larger
    of the difference over ``a``'s frame (``b`` padded with zeros and windowed) and over
    ``b``'s frame (``a`` padded and windowed at the opposite offset).
    """
    c = a.shape[1]
    pad = ((0, 0), (c - 1, c - 1), (c - 1, c - 1))
    windows_a = np.lib.stride_tricks.sliding_window_view(np.pad(a, pad), (c, c), axis=(1, 2))
    # (P, S, S, C, C) windows of the padded a against every b: over b's frame
    over_b = np.abs(windows_a[:, None] - b8[:, :, None, None]).max(axis=(-1, -2))
    b_pad = np.pad(b8, ((0, 0), (0, 0), *pad[1:]))
    windows_b = np.lib.stride_tricks.sliding_window_view(b_pad, (c, c), axis=(2, 3))
    over_a = np.abs(windows_b - a[:, None, None, None]).max(axis=(-1, -2))
    # window t of padded b vs a is b at offset (C - 1) - t from a: flip to match over_b's s
    both = np.maximum(over_b, over_a[:, :, ::-1, ::-1])
    return both.min(axis=(1, 2, 3))


@dataclass(frozen=True)
class NearestGoal:
    """Goal ``index`` of the checked set: its nearest reference goal and their distance."""

    index: int
    match: int
    distance_m: float


class NearIndex:
    """A reference goal set prepared for near-duplicate searches (frames, their 8 symmetries,
    the sorted changes of the lower bound).

    Parameters
    ----------
    reference : GoalSet
        The goals others must differ from (a training set).
    """

    def __init__(self, reference: GoalSet) -> None:
        self.reference = reference
        self._prepare(_frames(reference.heights, reference.h0)[1])

    def _prepare(self, size: int) -> None:
        self.size = size
        frames = _frames(self.reference.heights, self.reference.h0, size)[0]
        self._extent = _extents(frames)
        self._b8 = _symmetries(frames)
        self._parts = _sorted_parts(frames)

    def nearest(
        self,
        heights: np.ndarray,
        h0: float,
        within: float = max(REPORT_TOLS),
        first: bool = False,
        skip: np.ndarray | None = None,
    ) -> list[tuple[int, float] | None]:
        """Per goal of ``heights`` ``(N, H, W)`` [m] its nearest reference goal within
        ``within`` [m] as ``(index, distance)``, or None.

        ``first``: stop at the first reference goal within ``within`` (enough to reject a
        candidate; its distance is then that goal's, not the smallest). ``skip`` ``(N,)``: a
        reference index each goal is not compared with (itself, in a set against itself).
        """
        self._check_bed(h0)
        if len(self.reference) == 0 or len(heights) == 0:
            return [None] * len(heights)
        a, parts_a, extent_a = self._query(heights, h0)
        found: list[tuple[int, float] | None] = []
        for i in range(len(a)):
            bound = np.abs(self._parts - parts_a[i]).max(axis=(1, 2))
            if skip is not None:
                bound[skip[i]] = np.inf
            order = np.argsort(bound, kind="stable")
            order = order[bound[order] <= within]
            best, best_j = np.inf, -1
            for start in range(0, order.size, CHUNK):
                part = order[start : start + CHUNK]
                if bound[part[0]] > min(best, within):
                    break  # no later pair can come nearer than the nearest found
                dist = self._exact(a[i], extent_a[i], part)
                k = int(dist.argmin())
                if dist[k] < best:
                    best, best_j = float(dist[k]), int(part[k])
                if first and best <= within:
                    break
            found.append((best_j, best) if best <= within else None)
        return found

    def _check_bed(self, h0: float) -> None:
        if h0 != self.reference.h0:
            raise ConfigError(
                f"goals at h0 = {h0} m cannot be compared with h0 = {self.reference.h0} m"
            )

    def _query(self, heights: np.ndarray, h0: float) -> tuple[np.ndarray, ...]:
        """``(frames, sorted parts, extents)`` of the queried goals, on the reference's frame
        size (grown first if the queried goals need a larger one)."""
        size = _frames(heights, h0)[1]
        if size > self.size:
            self._prepare(size)
        a = _frames(heights, h0, self.size)[0]
        return a, _sorted_parts(a), _extents(a)

    def _exact(self, a: np.ndarray, extent: int, part: np.ndarray) -> np.ndarray:
        """Distances of frame ``a`` (of extent ``extent``) to reference goals ``part``, on frames
        cropped to the largest extent among them: every change lies in the top-left corner
        of its frame, so the crop loses nothing and saves most of the shifts."""
        c = max(int(extent), int(self._extent[part].max()), 1)
        b8 = self._b8[part][:, :, :c, :c]
        return _exact(np.broadcast_to(a[:c, :c], (part.size, c, c)), b8)

    def within(self, heights: np.ndarray, h0: float, tol: float = RULE_TOL) -> list[np.ndarray]:
        """Per goal of ``heights`` ``(N, H, W)`` [m] every reference index within ``tol`` [m]
        of it (sorted), each by the exact distance."""
        self._check_bed(h0)
        if len(self.reference) == 0 or len(heights) == 0:
            return [np.zeros(0, dtype=np.int64) for _ in range(len(heights))]
        a, parts_a, extent_a = self._query(heights, h0)
        found = []
        for i in range(len(a)):
            bound = np.abs(self._parts - parts_a[i]).max(axis=(1, 2))
            candidates = np.flatnonzero(bound <= tol)
            hits = [
                part[self._exact(a[i], extent_a[i], part) <= tol]
                for part in np.array_split(candidates, max(1, -(-candidates.size // CHUNK)))
            ]
            found.append(np.concatenate(hits) if hits else np.zeros(0, dtype=np.int64))
        return found


def nearest_goals(
    goals: GoalSet, reference: GoalSet, within: float = max(REPORT_TOLS), skip_self: bool = False
) -> list[NearestGoal]:
    """The nearest reference goal of every goal of ``goals`` that has one within ``within``.

    Parameters
    ----------
    goals, reference : GoalSet
        The checked goals (a test set) and those they must differ from (the training set).
    within : float
        Largest distance looked for [m]; goals with no reference goal this near are left out.
    skip_self : bool
        ``goals`` is ``reference``: compare each goal with the others only.

    Returns
    -------
    list of NearestGoal
        In the order of ``goals``; ``distance_m`` the exact distance (module docstring).
    """
    _check_grids(goals, reference)
    skip = np.arange(len(goals)) if skip_self else None
    hits = NearIndex(reference).nearest(goals.heights, goals.h0, within, skip=skip)
    return [NearestGoal(i, hit[0], hit[1]) for i, hit in enumerate(hits) if hit is not None]


def _check_grids(goals: GoalSet, reference: GoalSet) -> None:
    if goals.cell_size != reference.cell_size or goals.h0 != reference.h0:
        raise ConfigError(
            "goal sets on different grids cannot be compared: cells of "
            f"{goals.cell_size * 1e3:g} mm at h0 = {goals.h0 * 1e3:g} mm against "
            f"{reference.cell_size * 1e3:g} mm at h0 = {reference.h0 * 1e3:g} mm"
        )


def near_duplicates_per_family(
    goals: GoalSet, found: list[NearestGoal], tols: tuple[float, ...] = REPORT_TOLS
) -> dict[str, dict]:
    """``family -> {"goals": n, tol_mm: count within tol, ..., "median_mm": ...}``, in the
    order the families first appear; the median over the family's goals that have a reference
    goal within the largest tolerance."""
    families = np.asarray(goals.families)
    distance = np.full(len(goals), np.inf)
    distance[[f.index for f in found]] = [f.distance_m for f in found]
    rows = {}
    for family in dict.fromkeys(families.tolist()):
        mine = distance[families == family]
        row: dict = {"goals": int(mine.size)}
        for tol in tols:
            row[f"{tol * 1e3:g} mm"] = int((mine <= tol).sum())
        near = mine[np.isfinite(mine)]
        row["median_mm"] = float(np.median(near) * 1e3) if near.size else None
        rows[str(family)] = row
    return rows


def near_duplicate_groups(goals: GoalSet, tol: float = RULE_TOL) -> np.ndarray:
    """Group label ``(N,)`` of every goal: the connected parts of the graph whose edges join
    near-duplicates (distance at most ``tol`` [m]), labelled 0, 1, ... in order of first goal.

    Two goals in different groups are never near-duplicates, so a split along groups has no
    near-duplicate across it.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(goals) == 0:
        return np.zeros(0, dtype=np.int64)
    # goals equal under a symmetry and a shift are one shape: search between shapes only
    frames8 = _symmetries(_frames(goals.heights, goals.h0)[0])
    flat = frames8.reshape(len(goals) * 8, -1)
    symmetry_id = np.unique(flat, axis=0, return_inverse=True)[1].reshape(len(goals), 8)
    shapes, first_goal, shape_of = np.unique(
        symmetry_id.min(axis=1), return_index=True, return_inverse=True
    )
    distinct = goals.subset(first_goal)
    neighbours = NearIndex(distinct).within(distinct.heights, distinct.h0, tol)
    rows = np.repeat(np.arange(shapes.size), [n.size for n in neighbours])
    cols = np.concatenate(neighbours)
    graph = coo_matrix((np.ones(rows.size), (rows, cols)), shape=(shapes.size,) * 2)
    labels = connected_components(graph, directed=False)[1][shape_of.ravel()]
    # relabel in order of each group's first goal, so labels do not depend on scipy's order
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(np.argsort(first))
    return order[labels]
