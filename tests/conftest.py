"""Shared fixtures: small goal sets generated on the fly (fast, independent of shipped files)."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.goals import GoalSet, generate_goal_set


@pytest.fixture(scope="session")
def small_goals() -> GoalSet:
    """Three goals of each generated family but fresco (which needs meshes or is slower)."""
    parts = [
        generate_goal_set(family, 3, seed=7, split="test")
        for family in ("rectangle", "l", "polygon")
    ]
    return GoalSet.from_goals([goal for part in parts for goal in part])


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
