import numpy as np
import pytest

from sandshape.env import rewards as rw
from sandshape.env.config import RewardConfig, ShapingReward

H0 = 0.06


def _goal():
    goal = np.full((1, 4, 4), H0)
    goal[0, 1:3, 1:3] = H0 - 0.01  # a 2 x 2 pit 10 mm deep
    return goal


def test_shaping_distance_hand_computed():
    goal = _goal()
    flat = np.full_like(goal, H0)
    # 4 cells of 10 mm over 16 cells
    assert rw.shaping_distance(goal, flat, H0)[0] == pytest.approx(2.5)
    piled = flat.copy()
    piled[0, 0, 0] = H0 + 0.02  # piles above h0 are ignored
    assert rw.shaping_distance(goal, piled, H0)[0] == pytest.approx(2.5)
    done = goal.copy()
    assert rw.shaping_distance(goal, done, H0)[0] == pytest.approx(0.0)


def test_outside_distance_counts_only_outside_cells():
    goal = _goal()
    heights = goal.copy()
    heights[0, 0, 0] = H0 + 0.006  # 6 mm pile outside, 12 outside cells
    heights[0, 1, 1] = H0  # unfinished goal cell: not counted here
    mask = goal < H0 - 1e-4
    assert rw.outside_distance(goal, heights, mask)[0] == pytest.approx(0.5)


def test_delta_reward_is_alpha_c_times_improvement():
    config = RewardConfig(shaping=ShapingReward.DELTA)
    state = rw.RewardState.start(np.array([2.5]), np.array([0.0]))
    assert rw.shaping_reward(config, state, np.array([2.0]), np.array([0.0]))[0] == pytest.approx(
        5000 * 0.5
    )
    # a setback costs as much
    assert rw.shaping_reward(config, state, np.array([2.2]), np.array([0.0]))[0] == pytest.approx(
        -5000 * 0.2
    )


def test_progressive_reward_rewards_only_new_bests_and_penalises_new_damage():
    config = RewardConfig(shaping=ShapingReward.PROGRESSIVE)
    state = rw.RewardState.start(np.array([2.5]), np.array([0.0]))
    assert rw.shaping_reward(config, state, np.array([2.0]), np.array([0.0]))[0] == pytest.approx(
        2500
    )
    # worse than the best: no reward, no penalty
    assert rw.shaping_reward(config, state, np.array([2.3]), np.array([0.0]))[0] == 0.0
    # new damage outside: penalty alpha_f * increase over the furthest so far
    assert rw.shaping_reward(config, state, np.array([2.3]), np.array([0.1]))[0] == pytest.approx(
        -100
    )
    # the same damage again is not penalised twice
    assert rw.shaping_reward(config, state, np.array([2.3]), np.array([0.1]))[0] == 0.0


def test_movement_reward_has_a_gradient_towards_the_goal():
    goal = _goal()
    mask = goal < H0 - 1e-4
    heights_above = np.array([0.2, 0.1, 0.05, 0.02])
    ee = np.stack([np.full(4, 0.015), np.full(4, 0.015), H0 - 0.01 + heights_above], axis=1)
    goals, masks = np.repeat(goal, 4, axis=0), np.repeat(mask, 4, axis=0)
    distance = rw.distance_to_goal_area(ee, goals, masks, 0.01)
    np.testing.assert_allclose(distance, heights_above)
    inside = rw.over_goal_area(ee, np.repeat(mask, 4, axis=0), 0.01)
    assert inside.all()
    reward = rw.movement_reward(distance, inside, 10.0)
    assert np.all(np.diff(reward) > 0)  # closer is better, strictly
    assert np.all((reward > 0) & (reward <= 1))


def test_movement_reward_outside_the_goal_area_is_negative():
    goal = _goal()
    mask = goal < H0 - 1e-4
    ee = np.array([[0.025 + 0.1, 0.025, H0 - 0.01]])  # 10 cm right of the pit's edge cell
    distance = rw.distance_to_goal_area(ee, goal, mask, 0.01)
    assert distance[0] == pytest.approx(0.1)
    inside = rw.over_goal_area(ee, mask, 0.01)
    assert not inside[0]
    assert rw.movement_reward(distance, inside, 10.0)[0] == pytest.approx(-np.tanh(1.0))


def test_distance_to_goal_area_is_the_nearest_point_by_euclidean_norm_to_the_bit():
    rng = np.random.default_rng(5)
    goal = H0 - 0.02 * rng.random((6, 8, 10))
    centres = (np.arange(10) + 0.5) * 0.01, (np.arange(8) + 0.5) * 0.01
    points = np.stack([*np.broadcast_arrays(centres[0][None, None, :], centres[1][None, :, None],
                                            goal)], axis=-1)  # fmt: skip
    mask = rng.random(goal.shape) < 0.3
    mask[:, 0, 0] = True  # every box has a goal area
    ee = rng.random((6, 3)) * [0.1, 0.08, 0.1]
    expected = np.where(mask, np.linalg.norm(points - ee[:, None, None, :], axis=-1), np.inf)
    distance = rw.distance_to_goal_area(ee, goal, mask, 0.01)
    assert np.array_equal(distance, expected.min(axis=(1, 2)))
