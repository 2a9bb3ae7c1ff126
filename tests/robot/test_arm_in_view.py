"""The arm in the camera's view: link capsules, occlusion of H^R, one camera pose."""

from __future__ import annotations

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.height_source import PrivilegedHeights, make_height_source
from sandshape.robot.embodiment import UR5eEmbodiment

FLAT = 1e-6


def core_at(robot: str, tool: np.ndarray) -> ShapingCore:
    core = ShapingCore(EnvConfig(height_source="reconstructed", robot=robot), len(tool))
    core.reset(np.full((len(tool), 32, 32), core.config.sand.h0), tool)
    core.step(np.zeros((len(tool), 3)))
    return core


def test_link_capsules_form_the_chain_down_to_the_vertical_tool():
    arm = UR5eEmbodiment(EnvConfig(), 2)
    from sandshape.sim import SandSim

    sim = SandSim(EnvConfig().sand, batch_size=2)
    tool = np.array([[0.16, 0.16, 0.07], [0.05, 0.28, 0.10]])
    arm.reset(sim, tool, np.arange(2))
    capsules = arm.occluders(sim).capsules
    assert capsules.shape == (2, 6, 7)
    ends, starts = capsules[:, :, 3:6], capsules[:, :, 0:3]
    # one unbroken chain: each link's capsule meets the next one's (MuJoCo points each capsule
    # axis from the child joint to the parent) ...
    assert np.abs(ends[:, 1:] - starts[:, :-1]).max() < 1e-9
    # ... from the base on the floor to the flange 15 cm straight above the tool bottom
    points = np.concatenate([starts, ends], axis=1)
    flange = tool + [0.0, 0.0, 0.15]
    assert np.abs(points - flange[:, None]).sum(axis=2).min(axis=1).max() < 1e-9
    assert np.abs(points - [0.16, -0.30, 0.0]).sum(axis=2).min(axis=1).max() < 1e-9


def test_the_arm_occludes_the_reconstructed_heights_and_is_not_taken_for_sand():
    tool = np.array([[0.16, 0.16, 0.07], [0.27, 0.27, 0.07]])
    point, arm = core_at("kinematic", tool), core_at("ur5e", tool)
    assert arm.height_source.robot_geometry == arm.embodiment.occluders
    assert point.height_source.robot_geometry is None
    seen_point = point.height_source.last.observed
    seen_arm = arm.height_source.last.observed
    # the arm hides cells the tool alone leaves in view, never the other way round
    assert (seen_arm <= seen_point).all()
    assert (seen_point & ~seen_arm).sum(axis=(1, 2)).min() > 5
    # the arm's own points are dropped: every cell still seen reads the flat bed
    assert np.abs(arm.height_source.last.heights[seen_arm] - arm.config.sand.h0).max() < FLAT


def test_sources_without_a_robot_hook_are_built_as_before():
    source = make_height_source(EnvConfig(), 2, robot_geometry=lambda sim: None)
    assert isinstance(source, PrivilegedHeights)


def test_link_capsules_from_joint_angles_equal_the_mujoco_geoms():
    from sandshape.robot import RobotConfig
    from sandshape.robot.arm import ArmBatch
    from sandshape.sim import SandConfig

    robot = RobotConfig()
    arm = ArmBatch(robot, SandConfig(), 1)
    arm.place(np.array([0]), np.array([[0.10, 0.20, 0.03]]))
    mujoco_caps = arm.link_capsules()[0]
    pinocchio_caps = arm.kinematics.link_capsules(arm.qpos[0])
    flipped = np.concatenate([mujoco_caps[:, 3:6], mujoco_caps[:, :3], mujoco_caps[:, 6:]], 1)
    same = np.abs(pinocchio_caps - mujoco_caps).max(axis=1) < 1e-9
    reversed_ = np.abs(pinocchio_caps - flipped).max(axis=1) < 1e-9
    assert (same | reversed_).all()
