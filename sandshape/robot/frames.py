"""Frames of a real UR5e beside the sand box: the box frame, the controller's Base, ROS base_link.

- **Box frame**: sandshape's world (origin at the box corner on its floor, x along the grid's
  columns, y along its rows, z up) [m].
- **Base** (what UR's controller and pendant call the Base frame, and what ur_rtde's
  ``getActualTCPPose`` reports): the standard DH frame 0 of the UR5e, z up along joint 1. It
  stands at ``RobotConfig.base_position`` in the box frame, turned by ``base_yaw`` about z.
- **ROS base_link** (``ur_description``): the DH frame 0 turned by pi about z; ROS's
  ``base`` frame equals the controller's Base.

With the default placement the box centre (0.16, 0.16, 0) m reads X = -0.46 m, Y = 0 in the
controller's Base frame and X = +0.46 m in ROS ``base_link``. Joint angles are the same in all
of them.
"""

from __future__ import annotations

import numpy as np

from sandshape.robot.config import RobotConfig


def _yaw(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_to_base(points: np.ndarray, robot: RobotConfig | None = None) -> np.ndarray:
    """Box-frame points ``(..., 3)`` [m] in the controller's Base frame (DH frame 0) [m]."""
    robot = robot or RobotConfig()
    offset = np.asarray(points, dtype=np.float64) - np.asarray(robot.base_position)
    return offset @ _yaw(robot.base_yaw)  # R^T p for row vectors


def base_to_box(points: np.ndarray, robot: RobotConfig | None = None) -> np.ndarray:
    """Inverse of :func:`box_to_base`: Base-frame points ``(..., 3)`` in the box frame [m]."""
    robot = robot or RobotConfig()
    rotated = np.asarray(points, dtype=np.float64) @ _yaw(robot.base_yaw).T
    return rotated + np.asarray(robot.base_position)


def box_to_base_link(points: np.ndarray, robot: RobotConfig | None = None) -> np.ndarray:
    """Box-frame points ``(..., 3)`` in ROS ``base_link`` (the Base frame turned by pi) [m]."""
    base = box_to_base(points, robot)
    return base * np.array([-1.0, -1.0, 1.0])
