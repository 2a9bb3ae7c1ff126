"""Goal, GoalSet, goal mask, placement and shifts."""

from __future__ import annotations

import numpy as np
import pytest
from goal_helpers import pit

from sandshape.errors import ConfigError
from sandshape.goals import (
    GOAL_MASK_TOL,
    Goal,
    GoalSet,
    generate_goal_set,
    goal_mask,
    place_goal,
    random_shift,
)


def test_goal_mask_tolerance_and_batches(config):
    heights = np.full((2, 4, 4), config.h0)
    heights[0, 1, 1] = config.h0 - 2 * GOAL_MASK_TOL
    heights[1, 2, 2] = config.h0 - 0.5 * GOAL_MASK_TOL  # shallower than the tolerance
    mask = goal_mask(heights, config.h0)
    assert mask.shape == (2, 4, 4)
    assert mask[0].sum() == 1 and mask[0, 1, 1]
    assert not mask[1].any()


def test_goal_properties(config):
    heights = pit(config, slice(14, 18), slice(13, 19), 0.01)
    goal = Goal(heights, config.cell_size, config.h0, "rectangle", 7, {"a": 1})
    assert goal.mask().sum() == 24
    assert goal.area == pytest.approx(24e-4)
    assert goal.depth == pytest.approx(0.01)
    assert goal.volume == pytest.approx(24e-4 * 0.01)
    assert not goal.heights.flags.writeable
    with pytest.raises(ConfigError):
        Goal(heights, config.cell_size, config.h0, "triangle")
    with pytest.raises(ConfigError):
        Goal(heights[0], config.cell_size, config.h0)
    with pytest.raises(ConfigError):
        Goal(heights, config.cell_size, config.h0, params={"x": object()})


def test_goal_set_indexing_subset_iteration():
    goals = generate_goal_set("all", 2, seed=3)
    assert len(goals) == 8
    assert (
        goals.families.tolist() == ["rectangle"] * 2 + ["l"] * 2 + ["polygon"] * 2 + ["fresco"] * 2
    )
    assert goals.seeds.dtype == np.int64 and goals.heights.shape == (8, 32, 32)
    last = goals[-1]
    assert last.family == "fresco" and last.seed == goals.seeds[7]
    np.testing.assert_array_equal(last.heights, goals.heights[7])
    sub = goals.subset([5, 0])
    assert sub.families.tolist() == ["polygon", "rectangle"]
    assert sub.params[1] == goals.params[0]
    assert [g.family for g in goals] == goals.families.tolist()
    again = GoalSet.from_goals(list(goals))
    np.testing.assert_array_equal(again.heights, goals.heights)
    assert again.params == goals.params
    with pytest.raises(IndexError):
        goals[8]
    np.testing.assert_allclose(goals.areas, [g.area for g in goals])
    np.testing.assert_allclose(goals.depths, [g.depth for g in goals])


def test_from_goals_rejects_mixed_grids(config):
    a = Goal(pit(config, slice(15, 18), slice(15, 18), 0.005), 0.01, config.h0)
    b = Goal(np.full((20, 20), config.h0), 0.01, config.h0)
    with pytest.raises(ConfigError):
        GoalSet.from_goals([a, b])
    with pytest.raises(ConfigError):
        GoalSet.from_goals([])


def test_place_goal_shifts_whole_cells(config):
    heights = pit(config, slice(14, 18), slice(13, 19), 0.01)
    moved = place_goal(heights, (3, -2), config.h0)
    np.testing.assert_array_equal(
        goal_mask(moved, config.h0), np.roll(heights < config.h0, (3, -2), (0, 1))
    )
    assert moved.sum() == pytest.approx(heights.sum())  # same imprint, refilled with h0
    np.testing.assert_array_equal(place_goal(heights, (0, 0), config.h0), heights)


def test_place_goal_refuses_leaving_the_window(config):
    heights = pit(config, slice(6, 10), slice(13, 19), 0.01)  # rows 6-9; window rows 3-28
    place_goal(heights, (-3, 0), config.h0)  # row 3: still inside
    with pytest.raises(ConfigError, match="window"):
        place_goal(heights, (-4, 0), config.h0)
    with pytest.raises(ConfigError):
        place_goal(heights, (0.5, 0), config.h0)
    with pytest.raises(ConfigError):
        place_goal(heights, (0, 0), config.h0, window=40)


def test_every_shipped_style_goal_places_at_every_shift():
    goals = generate_goal_set("all", 5, seed=11)
    for dy in range(-3, 4):
        for dx in range(-3, 4):
            moved = place_goal(goals.heights, (dy, dx), goals.h0)
            np.testing.assert_allclose(moved.sum(axis=(1, 2)), goals.heights.sum(axis=(1, 2)))
            np.testing.assert_array_equal(
                np.sort(moved, axis=None), np.sort(goals.heights, axis=None)
            )


def test_random_shift_uniform_integers():
    rng = np.random.default_rng(0)
    shifts = np.array([random_shift(rng) for _ in range(4000)])
    assert shifts.min() == -3 and shifts.max() == 3
    counts = np.unique(shifts[:, 0], return_counts=True)[1]
    assert len(counts) == 7 and counts.min() > 450  # ~571 each
    assert all(isinstance(v, int) for v in random_shift(rng, max_shift=1))
