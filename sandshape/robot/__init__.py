"""The UR5e arm: kinematics (Pinocchio), MuJoCo model and controller, Ruckig trajectories.

Nothing heavy is imported here; ``pinocchio``, ``mujoco`` and ``ruckig`` load with the modules
that use them (:mod:`~sandshape.robot.kinematics`, :mod:`~sandshape.robot.mujoco_model`,
:mod:`~sandshape.robot.trajectory`).
"""

from sandshape.robot.config import (
    DH_A,
    DH_ALPHA,
    DH_D,
    UR5E_LIMITS,
    JointLimits,
    RobotConfig,
    TrajectoryFileError,
    UnreachableError,
)

__all__ = [
    "DH_A",
    "DH_ALPHA",
    "DH_D",
    "UR5E_LIMITS",
    "JointLimits",
    "RobotConfig",
    "TrajectoryFileError",
    "UnreachableError",
]
