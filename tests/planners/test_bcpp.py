import numpy as np
import pytest

from sandshape.env import EnvConfig
from sandshape.episodes.strategy import EpisodeBatch
from sandshape.planners import BcppConfig, BcppStrategy, plan_bcpp
from sandshape.planners.bcpp import footprint_cells, region_order
from sandshape.planners.boustrophedon import decompose, intervals
from sandshape.planners.follower import WaypointFollower
from sandshape.sim.config import SandConfig

SAND = SandConfig()
H0 = SAND.h0


def _covered(plan, shape) -> np.ndarray:
    """Cells under the footprint at any waypoint below the flat bed."""
    covered = np.zeros(shape, dtype=bool)
    for x, y, z in plan.waypoints:
        if z < H0:
            rows, cols = footprint_cells(x, y, SAND)
            covered[rows, cols] = True
    return covered


def _l_goal() -> np.ndarray:
    goal = np.full(SAND.grid_shape, H0)
    goal[10:19, 10:14] = H0 - 0.005
    goal[15:19, 14:20] = H0 - 0.005
    return goal


def _two_regions() -> np.ndarray:
    goal = np.full(SAND.grid_shape, H0)
    goal[6:11, 6:11] = H0 - 0.005
    goal[20:25, 19:26] = H0 - 0.008
    return goal


@pytest.mark.parametrize("make_goal", [_l_goal, _two_regions])
def test_bcpp_covers_every_goal_cell(make_goal):
    goal = make_goal()
    mask = goal < H0 - 1e-4
    plan = plan_bcpp(goal, mask, np.array([0.16, 0.16, 0.1]), SAND)
    covered = _covered(plan, mask.shape)
    assert covered[mask].all()
    # it sweeps the region's cells, not its bounding box: little spill outside
    assert (covered & ~mask).sum() <= 0.35 * mask.sum()


def test_two_regions_are_visited_nearest_first_and_lifted_between():
    goal = _two_regions()
    mask = goal < H0 - 1e-4
    near_second = np.array([0.22, 0.22, 0.1])
    plan = plan_bcpp(goal, mask, near_second, SAND)
    assert len(plan.regions) == 2
    assert plan.regions[0].centroid[0] > plan.regions[1].centroid[0]  # the far-right one first
    # between the regions the tool travels at the clearance height
    lift = H0 + BcppConfig().clearance
    first_count = plan.regions[0].n_waypoints
    assert plan.waypoints[first_count - 1, 2] == pytest.approx(lift)
    assert plan.waypoints[first_count, 2] == pytest.approx(lift)


def test_waypoint_depth_is_the_goal_surface():
    goal = np.full(SAND.grid_shape, H0)
    goal[12:18, 12:18] = H0 - 0.007
    mask = goal < H0 - 1e-4
    plan = plan_bcpp(goal, mask, np.array([0.16, 0.16, 0.1]), SAND)
    in_sand = plan.waypoints[plan.waypoints[:, 2] < H0]
    np.testing.assert_allclose(in_sand[:, 2], H0 - 0.007)
    depth_min = plan_bcpp(goal, mask, np.zeros(3), SAND, BcppConfig(tool_depth="lowest"))
    assert depth_min.waypoints[:, 2].min() == pytest.approx(H0 - 0.007)


def test_sweep_lines_alternate_direction():
    goal = np.full(SAND.grid_shape, H0)
    goal[10:16, 10:20] = H0 - 0.005
    plan = plan_bcpp(goal, goal < H0 - 1e-4, np.array([0.1, 0.1, 0.1]), SAND)
    sweep = plan.waypoints[plan.waypoints[:, 2] < H0]
    lines = [sweep[sweep[:, 1] == y] for y in np.unique(sweep[:, 1])]
    assert len(lines) == 3
    directions = [np.sign(line[-1, 0] - line[0, 0]) for line in lines]
    assert directions[0] == -directions[1] == directions[2]


def test_u_shape_splits_into_boustrophedon_cells():
    region = np.zeros((12, 12), dtype=bool)
    region[2:10, 2:4] = region[2:10, 8:10] = True  # two legs
    region[8:10, 2:10] = True  # joined at the bottom
    cells = decompose(region, band_height=2)
    assert len(cells) == 3  # left leg, right leg, bottom bar (a merge event)
    assert intervals(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]


def test_region_order_is_a_greedy_nearest_neighbour_tour():
    centroids = np.array([[0.0, 0.3], [0.0, 0.1], [0.0, 0.2]])
    assert region_order(centroids, np.array([0.0, 0.0])) == [1, 2, 0]


def test_follower_reaches_every_waypoint_in_the_expected_steps():
    from sandshape.env.core import ShapingCore

    goal = _l_goal()
    mask = goal < H0 - 1e-4
    config = EnvConfig()
    start = np.array([0.05, 0.25, 0.1])
    plan = plan_bcpp(goal, mask, start, SAND)
    core = ShapingCore(config, 1)
    obs = core.reset(goal[None], start[None])
    follower = WaypointFollower([plan.waypoints], config)
    for _ in range(plan.expected_steps(config.max_delta)):
        obs, *_ = core.step(follower.act(obs))
    follower.act(obs)
    assert follower.done.all()
    np.testing.assert_allclose(core.ee_pos[0], plan.waypoints[-1], atol=1e-6)


def test_strategy_horizon_is_the_plan_length_not_forty():
    goal = np.full(SAND.grid_shape, H0)
    goal[8:18, 8:18] = H0 - 0.005
    mask = goal < H0 - 1e-4
    batch = EpisodeBatch(
        goal[None],
        mask[None],
        np.array([[0.16, 0.16, 0.1]]),
        EnvConfig(),
        (np.random.default_rng(0),),
    )
    strategy = BcppStrategy()
    strategy.reset(batch, {})
    assert strategy.horizon[0] == strategy.plans[0].expected_steps(0.04) > 40


def test_overshoot_pushes_each_line_past_the_edge_to_the_surface():
    goal = np.full(SAND.grid_shape, H0)
    goal[10:14, 10:16] = H0 - 0.006
    mask = goal < H0 - 1e-4
    plain = plan_bcpp(goal, mask, np.array([0.1, 0.1, 0.1]), SAND)
    pushed = plan_bcpp(goal, mask, np.array([0.1, 0.1, 0.1]), SAND, BcppConfig(overshoot=1))
    exits = pushed.waypoints[np.isclose(pushed.waypoints[:, 2], H0)]
    assert len(exits) == 2  # one per sweep line
    line_ends = {0.11, 0.15}  # tool centres covering columns 10-11 and 14-15
    for x, _, _ in exits:
        assert min(abs(x - end) for end in line_ends) == pytest.approx(0.01)
    assert len(pushed.waypoints) == len(plain.waypoints) + 2
