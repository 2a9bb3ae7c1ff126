"""A validation split with no near-duplicate across it.

A random share of a training set is not held out: with whole-centimetre rectangles and
L shapes, most goals drawn that way have a twin (equal up to a translation, flip or rotation,
within 1 mm) left in the training part, so "validation" would score memorised goals. Goals are
therefore held out by whole groups of near-duplicates (:func:`near_duplicate_groups`), family
by family, so that no held-out goal is a near-duplicate of a goal left in.
"""

from __future__ import annotations

import hashlib

import numpy as np

from sandshape.errors import ConfigError
from sandshape.goals.goal import GoalSet
from sandshape.goals.near import RULE_TOL, near_duplicate_groups

#: Seed of the split: one validation set for every training seed, the one that
#: ``--goals validation`` names.
SPLIT_SEED = 0

_GROUPS: dict[tuple[str, float], np.ndarray] = {}


def held_out_groups(goals: GoalSet, tol: float = RULE_TOL) -> np.ndarray:
    """:func:`near_duplicate_groups` of ``goals``, computed once per process for each set."""
    key = (hashlib.sha1(np.ascontiguousarray(goals.heights).tobytes()).hexdigest(), tol)
    if key not in _GROUPS:
        _GROUPS[key] = near_duplicate_groups(goals, tol)
    return _GROUPS[key]


def split_apart(
    goals: GoalSet, fraction: float, seed: int = SPLIT_SEED, tol: float = RULE_TOL
) -> tuple[GoalSet, GoalSet]:
    """``(train, validation)`` parts of ``goals`` with no near-duplicate across them.

    Per family, groups of near-duplicates are taken whole (with any members of other families)
    in a seeded random order while they fit in ``round(fraction * n)`` goals of the family (at
    least one group per family that has two); the held-out share of a family whose groups
    are large (rectangles) can therefore fall below ``fraction``.

    Parameters
    ----------
    goals : GoalSet
        The set to split (the shipped training set).
    fraction : float
        Share of each family to hold out, in (0, 1).
    seed : int
        Seed of the order the groups are taken in.
    tol : float
        Near-duplicate tolerance in L∞ [m].
    """
    groups = held_out_groups(goals, tol)
    families = np.asarray(goals.families)
    rng = np.random.default_rng([seed, 0x5A11D])
    held = np.zeros(len(goals), dtype=bool)
    for family in sorted(set(families.tolist())):
        mine = families == family
        target = max(1, round(fraction * int(mine.sum())))
        ids, sizes = np.unique(groups[mine], return_counts=True)
        if ids.size < 2:
            continue  # a family of one group cannot be split apart: it stays in training
        # a group is held out whole, members of other families included
        taken = int((held & mine).sum())
        for k in rng.permutation(ids.size):
            if taken >= target:
                break
            if held[groups == ids[k]].any():  # taken whole with another family
                continue
            if taken + sizes[k] <= target or taken == 0 and sizes[k] == sizes.min():
                held |= groups == ids[k]
                taken += int(sizes[k])
    if not held.any():
        raise ConfigError(
            f"no goal of these {len(goals)} can be held out for validation: every family is one "
            "group of near-duplicates"
        )
    return goals.subset(~held), goals.subset(held)
