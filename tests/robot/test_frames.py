"""The controller's Base frame is DH frame 0; ROS base_link is the one turned by pi."""

from __future__ import annotations

import numpy as np

from sandshape.robot import RobotConfig
from sandshape.robot.frames import base_to_box, box_to_base, box_to_base_link
from sandshape.robot.kinematics import UR5eKinematics, dh_tool_pose


def test_box_centre_reads_minus_046_on_the_pendant():
    robot = RobotConfig()
    centre = np.array([0.16, 0.16, 0.0])
    assert np.allclose(box_to_base(centre, robot), [-0.46, 0.0, 0.0], atol=1e-12)
    assert np.allclose(box_to_base_link(centre, robot), [0.46, 0.0, 0.0], atol=1e-12)
    assert np.allclose(base_to_box(box_to_base(centre, robot), robot), centre)


def test_base_frame_is_the_dh_frame_the_kinematics_use():
    # the TCP position the controller reports is the DH chain's, without any turn by pi
    robot = RobotConfig()
    q = np.array(robot.home)
    tool_box = UR5eKinematics(robot).tool_position(q)
    at_origin = RobotConfig(base_position=(0.0, 0.0, 0.0), base_yaw=0.0)
    assert np.allclose(box_to_base(tool_box, robot), dh_tool_pose(q, at_origin)[:3, 3])
