"""The shipped goal sets in goals/: contents, rules and reproducibility."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.goals import (
    GENERATED_FAMILIES,
    default_goal_set_path,
    generate_goal_set,
    goal_rule_violations,
    load_goal_set,
)
from sandshape.sim import SandConfig

TEST_SEED, TRAIN_SEED = 1000, 2000  # as in goals/README.md


@pytest.fixture(scope="module")
def test_set():
    return load_goal_set(default_goal_set_path("test"))


@pytest.fixture(scope="module")
def train_set():
    return load_goal_set(default_goal_set_path("train"))


def test_test_set_is_the_benchmark(test_set):
    assert len(test_set) == 400 and test_set.shape == (32, 32)
    families, counts = np.unique(test_set.families, return_counts=True)
    assert sorted(families) == sorted(GENERATED_FAMILIES) and set(counts) == {100}
    assert {p["split"] for p in test_set.params} == {"test"}
    config = SandConfig()
    assert all(goal_rule_violations(h, config) == [] for h in test_set.heights)


def test_test_set_regenerates(test_set):
    for family in GENERATED_FAMILIES:
        fresh = generate_goal_set(family, 3, TEST_SEED, "test")
        first = test_set.subset(np.flatnonzero(test_set.families == family)[:3])
        np.testing.assert_array_equal(first.heights, fresh.heights)
        np.testing.assert_array_equal(first.seeds, fresh.seeds)
        assert first.params == fresh.params


def test_train_set_is_larger_and_disjoint(train_set, test_set):
    _, counts = np.unique(train_set.families, return_counts=True)
    assert len(counts) == 4 and counts.min() >= 500
    assert {p["split"] for p in train_set.params} == {"train"}
    assert not set(train_set.seeds.tolist()) & set(test_set.seeds.tolist())
    l_index = np.flatnonzero(train_set.families == "l")
    l_train = [train_set.params[i]["thickness_mm"] for i in l_index]
    assert max(l_train) <= 40
    fresh = generate_goal_set("polygon", 2, TRAIN_SEED, "train")
    first = train_set.subset(np.flatnonzero(train_set.families == "polygon")[:2])
    np.testing.assert_array_equal(first.heights, fresh.heights)


def test_shipped_files_are_small():
    assert default_goal_set_path("test").stat().st_size < 200_000
    assert default_goal_set_path("train").stat().st_size < 1_000_000
