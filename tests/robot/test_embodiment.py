"""The UR5e embodiment: the seam's contract, tracking, flags, determinism, B-CPP end to end."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.env.config import EnvConfig
from sandshape.env.episodes import paired_episode, placed_goal
from sandshape.episodes import metrics
from sandshape.errors import ConfigError
from sandshape.goals import goal_mask
from sandshape.planners import plan_bcpp
from sandshape.robot import RobotConfig
from sandshape.robot.embodiment import UR5eEmbodiment
from sandshape.sim import SandSim

ENV = EnvConfig()


def test_robot_options_of_the_env_build_the_arm_settings():
    env = EnvConfig(robot="ur5e:kp=300,ticks_per_step=2")
    arm = UR5eEmbodiment(env, 1)
    assert (arm.robot.kp, arm.robot.ticks_per_step) == (300.0, 2)
    assert UR5eEmbodiment(ENV, 1).robot == RobotConfig()  # a kinematic env: the defaults


def started(batch: int, start=(0.16, 0.16, 0.10)):
    arm = UR5eEmbodiment(ENV, batch)
    sim = SandSim(ENV.sand, batch_size=batch)
    actual = arm.reset(sim, np.tile(start, (batch, 1)), np.arange(batch))
    return arm, sim, actual


def test_reset_places_the_tool_exactly_and_in_the_sand_sim():
    arm, sim, actual = started(3)
    assert np.abs(actual - [0.16, 0.16, 0.10]).max() < 1e-9
    assert np.abs(sim.tool_pos - actual).max() < 1e-12
    assert arm.arm.tilt().max() < 1e-6


def test_arm_holds_still_against_gravity():
    arm, sim, actual = started(2)
    moved = arm.move(sim, actual)
    assert np.abs(moved - actual).max() < 1e-6


def test_move_tracks_a_one_centimetre_command_within_a_tenth_of_a_millimetre():
    arm, sim, actual = started(2)
    target = actual + [[0.01, 0.0, 0.0], [0.0, -0.01, -0.005]]
    moved = arm.move(sim, target)
    info = arm.info()
    assert info["tracking_error_m"].max() < 1e-4
    assert np.allclose(info["tracking_error_m"], np.linalg.norm(target - moved, axis=1))
    assert not info["unreachable"].any() and not info["torque_saturated"].any()
    assert info["tilt_rad"].max() < 1e-3
    # the sand sim saw the arm's actual tool, the forward kinematics of its joints now
    assert np.abs(sim.tool_pos - moved).max() < 1e-12
    for b in range(2):
        fk = arm.arm.kinematics.tool_position(arm.arm.qpos[b])
        assert np.abs(fk - moved[b]).max() < 1e-12


def test_tracking_lags_a_large_command_as_a_critically_damped_20hz_osc():
    robot = RobotConfig(ticks_per_step=1)
    arm = UR5eEmbodiment(ENV, 1, config=robot)
    sim = SandSim(ENV.sand, batch_size=1)
    start = arm.reset(sim, np.array([[0.16, 0.16, 0.10]]), np.array([0]))
    moved = arm.move(sim, start + [0.04, 0.0, 0.0])
    # one 50 ms tick of x'' = -kp x - kd x' from rest: (1 + w t) exp(-w t) of the step remains
    wt = np.sqrt(robot.kp) / robot.control_rate
    remaining = (1 + wt) * np.exp(-wt)
    assert np.linalg.norm(start + [0.04, 0, 0] - moved) == pytest.approx(0.04 * remaining, rel=0.05)


def test_far_command_is_flagged_not_raised_nor_clipped():
    arm, sim, actual = started(2)
    target = actual.copy()
    target[1] = [0.16, 1.5, 0.10]
    moved = arm.move(sim, target)
    info = arm.info()
    assert info["unreachable"].tolist() == [False, True]
    assert info["tracking_error_m"][1] > 0.1
    assert moved[1, 1] > actual[1, 1] + 0.02  # it did drive towards the command
    assert np.isfinite(moved).all()


def test_bad_target_shape_and_unreachable_workspace_are_config_errors():
    arm, sim, _ = started(2)
    with pytest.raises(ConfigError):
        arm.move(sim, np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="workspace"):
        UR5eEmbodiment(ENV, 1, config=RobotConfig(base_position=(0.16, -0.9, 0.0)))


def test_boxes_are_independent_and_runs_deterministic():
    commands = [np.array([0.17, 0.15, 0.07]), np.array([0.18, 0.15, 0.05])]
    runs = []
    for batch in (1, 3, 3):
        arm, sim, _ = started(batch)
        for command in commands:
            target = np.tile([0.16, 0.16, 0.10], (batch, 1))
            target[0] = command
            moved = arm.move(sim, target)
        runs.append((moved[0], sim.heights[0].copy()))
    assert np.array_equal(runs[1][0], runs[2][0]) and np.array_equal(runs[1][1], runs[2][1])
    assert np.abs(runs[0][0] - runs[1][0]).max() < 1e-12
    assert np.abs(runs[0][1] - runs[1][1]).max() < 1e-12


@pytest.fixture(scope="module")
def bcpp_batches(small_goals):
    from dataclasses import replace

    from sandshape.episodes.strategy import EpisodeBatch

    specs = [paired_episode(0, k, len(small_goals), ENV) for k in range(4)]
    placed = np.stack([placed_goal(small_goals, spec, ENV) for spec in specs])
    masks = goal_mask(placed, ENV.sand.h0)
    starts = np.stack([spec.ee_start for spec in specs])
    rngs = tuple(np.random.default_rng(k) for k in range(4))
    point = EpisodeBatch(placed, masks, starts, ENV, rngs)
    return point, replace(point, config=replace(ENV, robot="ur5e"))


@pytest.mark.slow
def test_bcpp_through_the_arm_shapes_like_the_point_tool(bcpp_batches):
    from sandshape.episodes.run import rollout
    from sandshape.planners import BcppStrategy

    point_batch, arm_batch = bcpp_batches
    placed, masks = point_batch.goals, point_batch.goal_masks
    planned = np.array(
        [plan_bcpp(placed[b], masks[b], point_batch.ee_start[b], ENV.sand).expected_steps(
            ENV.max_delta) for b in range(4)]
    )  # fmt: skip
    point = rollout(BcppStrategy(), point_batch)
    arm = rollout(BcppStrategy(), arm_batch)
    assert np.array_equal(point.horizon, planned)
    assert np.all(point.tracking_error == 0)
    # the arm finishes every plan (ends at its last waypoint, before the 3x cap), lagging a
    # little behind the point tool
    assert (arm.horizon > planned).all() and (arm.horizon < 2 * planned).all()
    last = np.array([plan_bcpp(placed[b], masks[b], point_batch.ee_start[b], ENV.sand)
                     .waypoints[-1] for b in range(4)])  # fmt: skip
    reached = arm.tool[np.arange(4), arm.horizon]
    assert np.abs(reached - last).max() < 1e-4
    h0 = ENV.sand.h0
    volume = h0 * placed[0].size
    assert np.allclose(arm.final.sum(axis=(1, 2)), volume, rtol=1e-9)
    diff_point = metrics.height_diff_mm(placed, point.final, masks)
    diff_arm = metrics.height_diff_mm(placed, arm.final, masks)
    assert np.abs(diff_arm - diff_point).max() < 0.5
    assert metrics.changed_percent(arm.final, masks, h0).min() > 50
    assert (arm.tracking_error > 0).all() and (arm.tracking_error < 1e-3).all()


def test_partial_reset_leaves_the_other_boxes_alone():
    arm = UR5eEmbodiment(ENV, 2)
    sim = SandSim(ENV.sand, batch_size=2)
    arm.reset(sim, np.array([[0.16, 0.16, 0.05]]), np.array([0]))  # pressed into the sand
    assert sim.heights[0].min() < ENV.sand.h0 - 0.005
    assert np.all(sim.heights[1] == ENV.sand.h0)  # the fresh arm hangs above the sand
    arm.reset(sim, np.array([[0.10, 0.10, 0.10]]), np.array([1]))
    before = sim.heights[0].copy()
    arm.reset(sim, np.array([[0.20, 0.20, 0.10]]), np.array([1]))
    assert np.array_equal(sim.heights[0], before)
    assert np.abs(sim.tool_pos[0] - [0.16, 0.16, 0.05]).max() < 1e-9
