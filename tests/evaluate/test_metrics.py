import numpy as np
import pytest

from sandshape.episodes.metrics import (
    changed_percent,
    execution_steps,
    height_diff_mm,
    sand_reentries,
    steps_to_first_exit,
)

H0 = 0.06


def test_height_diff_over_goal_cells_only():
    goal = np.full((1, 3, 3), H0)
    goal[0, 1, 1:3] = H0 - 0.010
    final = np.full_like(goal, H0)
    final[0, 1, 1] = H0 - 0.004  # 6 mm short
    final[0, 1, 2] = H0 - 0.012  # 2 mm too deep
    final[0, 0, 0] = H0 + 0.050  # a pile outside the goal area does not count
    mask = goal < H0 - 1e-4
    assert height_diff_mm(goal, final, mask)[0] == pytest.approx(4.0)


def test_changed_share_of_goal_cells():
    mask = np.zeros((1, 2, 2), dtype=bool)
    mask[0, 0] = True
    mask[0, 1, 0] = True  # three goal cells
    final = np.full((1, 2, 2), H0)
    final[0, 0, 0] = H0 - 0.003  # changed
    final[0, 0, 1] = H0 + 0.00005  # within the 0.1 mm tolerance: unchanged
    final[0, 1, 0] = H0 + 0.0005  # changed, but not by the coarse 1 mm tolerance
    final[0, 1, 1] = H0 - 0.01  # outside the goal area
    assert changed_percent(final, mask, H0)[0] == pytest.approx(200 / 3)
    assert changed_percent(final, mask, H0, tol=1e-3)[0] == pytest.approx(100 / 3)


@pytest.mark.parametrize(
    ("trace", "execution", "first_exit", "reentries"),
    [
        ("..xxxx...x", 10, 6, 1),  # approach from above does not end it; back after 3 out
        ("xx.xx..xxx", 10, 10, 0),  # never out for three steps
        ("xxx.......", 3, 3, 0),
        ("..........", 0, 0, 0),  # never in the sand
        ("xx..x", 5, 5, 0),  # back after two steps out: no exit
        ("x...x....xx", 11, 1, 2),
    ],
)
def test_execution_steps_hand_computed(trace, execution, first_exit, reentries):
    in_sand = np.array([[c == "x" for c in trace]])
    assert execution_steps(in_sand)[0] == execution
    assert steps_to_first_exit(in_sand)[0] == first_exit
    assert sand_reentries(in_sand)[0] == reentries


def test_execution_steps_respects_episode_lengths():
    in_sand = np.array([[True, True, False, False, False, True]])
    assert execution_steps(in_sand, np.array([3]))[0] == 2
    assert sand_reentries(in_sand, np.array([5]))[0] == 0
    assert sand_reentries(in_sand)[0] == 1
