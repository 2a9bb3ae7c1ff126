"""Robot pictures that need no OpenGL: the kinematic chain and the trajectory plot."""

from __future__ import annotations

import numpy as np

from sandshape.robot import RobotConfig
from sandshape.robot.kinematics import UR5eKinematics
from sandshape.robot.trajectory import plan_trajectory
from sandshape.robot.viz import plot_arm, plot_trajectory


def test_chain_and_trajectory_plots_are_written(tmp_path):
    waypoints = np.array([[0.16, 0.16, 0.08], [0.12, 0.14, 0.05], [0.14, 0.14, 0.05]])
    traj = plan_trajectory(waypoints)
    chain = plot_arm(traj.position[-1], tmp_path / "chain.png", tool_path=waypoints)
    plot = plot_trajectory(traj, tmp_path / "traj.png")
    for path in (chain, plot):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000


def test_joint_origins_run_from_the_base_to_the_tool():
    kin = UR5eKinematics(RobotConfig())
    q = np.asarray(RobotConfig().home)
    origins = kin.joint_origins(q)
    assert origins.shape == (8, 3)
    assert np.allclose(origins[0], RobotConfig().base_position)
    assert np.allclose(origins[-1], kin.tool_position(q))
    # the tool hangs straight down from the flange
    assert np.allclose(origins[-2] - origins[-1], [0, 0, 0.15], atol=1e-3)
