"""Validation held out by whole groups of near-duplicates, and the groups themselves."""

import numpy as np
import pytest

from sandshape.errors import ConfigError
from sandshape.goals import GoalSet
from sandshape.goals.near import NearIndex, near_duplicate_groups, nearest_goals
from sandshape.goals.split import split_apart

H0 = 0.06


def _box(rows: int, cols: int, depth: float = 0.01, at=(3, 4)) -> np.ndarray:
    d = np.zeros((24, 24))
    d[at[0] : at[0] + rows, at[1] : at[1] + cols] = depth
    return d


def _set(depths: list[np.ndarray], families: list[str]) -> GoalSet:
    n = len(depths)
    return GoalSet(
        np.stack([H0 - d for d in depths]), np.array(families), np.arange(n), [{}] * n, 0.01, H0
    )


def test_groups_join_chains_of_near_duplicates_and_nothing_else():
    a = _box(5, 3)
    turned = np.roll(np.rot90(a), (2, -1), axis=(0, 1))  # equal under a turn and a shift
    nudged = a.copy()
    nudged[4, 5] += 0.0008  # 0.8 mm from a
    nudged_more = nudged.copy()
    nudged_more[5, 5] += 0.0008  # 0.8 mm from nudged, 1.6 mm from a: joined through nudged
    other = _box(6, 3)  # one row longer: 10 mm from a
    groups = near_duplicate_groups(_set([a, other, turned, nudged, nudged_more], ["l"] * 5))
    assert groups.tolist() == [0, 1, 0, 0, 0]


def test_within_lists_every_reference_goal_inside_the_tolerance():
    a = _box(5, 3)
    nudged = a.copy()
    nudged[4, 5] += 0.0008
    reference = _set([_box(6, 3), a, np.rot90(nudged).copy(), a * 1.2], ["l"] * 4)
    (hits,) = NearIndex(reference).within((H0 - a)[None], H0, 1e-3)
    assert sorted(hits.tolist()) == [1, 2]


def _family_set() -> GoalSet:
    depths, families = [], []
    for family, sizes in (("rectangle", (3, 4, 5, 6, 7)), ("l", (2, 3, 4, 5, 6, 7))):
        for size in sizes:
            for copy in range(3):  # three copies of each shape, moved and turned
                d = _box(size, 2, at=(2 + copy, 3 + 2 * copy))
                depths.append(np.rot90(d, copy).copy())
                families.append(family)
    return _set(depths, families)


def test_split_leaves_no_near_duplicate_across_it_and_is_reproducible():
    goals = _family_set()
    train, val = split_apart(goals, 0.4)
    assert len(train) + len(val) == len(goals)
    assert set(val.families.tolist()) == {"rectangle", "l"}
    assert nearest_goals(val, train, within=1e-3) == []
    again = split_apart(goals, 0.4)[1]
    np.testing.assert_array_equal(again.heights, val.heights)
    # a random split of the same set would keep twins on both sides
    assert split_apart(goals, 0.4, seed=1)[1].heights.tobytes() != val.heights.tobytes()


def test_a_set_of_one_group_per_family_cannot_be_split():
    a = _box(5, 3)
    with pytest.raises(ConfigError, match="held out"):
        split_apart(_set([a, np.rot90(a).copy()], ["l", "l"]), 0.5)
