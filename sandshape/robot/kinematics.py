"""UR5e kinematics with Pinocchio: forward kinematics, Jacobians, damped least-squares IK.

The model is built from the standard DH parameters (:data:`~sandshape.robot.config.DH_A`, ...):
joint ``i`` turns about the z axis of DH frame ``i-1``, and frame ``i`` follows from frame
``i-1`` by ``Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``. The tool frame is the flange frame (frame 6)
moved ``tool_length`` along its z axis: the tool's bottom centre. All positions are in the box
frame (see :mod:`sandshape.robot.config`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from sandshape.robot.config import DH_A, DH_ALPHA, DH_D, LINK_MASSES, RobotConfig, UnreachableError

TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
"""Tool orientation the IK holds: z down, x along the box's x (the footprint stays axis-aligned)."""
MAX_IK_STEP = 0.3
"""Largest joint change of one IK iteration [rad]."""


def dh_transform(d: float, a: float, alpha: float, theta: float = 0.0) -> np.ndarray:
    """Homogeneous ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (4, 4)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def base_transform(robot: RobotConfig) -> np.ndarray:
    """Pose (4, 4) of the robot base (DH frame 0) in the box frame."""
    out = dh_transform(0.0, 0.0, 0.0, robot.base_yaw)
    out[:3, 3] = robot.base_position
    return out


def dh_tool_pose(q: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Closed-form DH chain: the tool-bottom pose (4, 4) in the box frame for joints ``q`` (6,).

    The independent reference the Pinocchio model is tested against.
    """
    pose = base_transform(robot)
    for i in range(6):
        pose = pose @ dh_transform(DH_D[i], DH_A[i], DH_ALPHA[i], float(q[i]))
    tool = np.eye(4)
    tool[2, 3] = robot.tool_length
    return pose @ tool


def _link_inertia(i: int) -> pin.Inertia:
    # Uniform rod from the joint to the next frame: the same approximation as the MuJoCo model.
    length = max(abs(DH_A[i]), abs(DH_D[i]))
    centre = np.array([DH_A[i] / 2, 0.0, DH_D[i] / 2])
    mass = LINK_MASSES[i]
    rod = mass * length**2 / 12
    return pin.Inertia(mass, centre, np.diag([rod, rod, rod]) + 1e-4 * np.eye(3))


def build_model(robot: RobotConfig) -> tuple[pin.Model, int]:
    """The Pinocchio model of the arm and the id of its ``tool`` frame."""
    model = pin.Model()
    limits = robot.limits
    placement = pin.SE3(base_transform(robot))
    parent = 0
    for i in range(6):
        joint = model.addJoint(
            parent,
            pin.JointModelRZ(),
            placement,
            f"joint{i + 1}",
            np.array([limits.torque[i]]),
            np.array([limits.velocity[i]]),
            np.array([-limits.position[i]]),
            np.array([limits.position[i]]),
        )
        model.appendBodyToJoint(joint, _link_inertia(i), pin.SE3.Identity())
        placement = pin.SE3(dh_transform(DH_D[i], DH_A[i], DH_ALPHA[i]))
        parent = joint
    model.addFrame(pin.Frame("flange", parent, placement, pin.FrameType.OP_FRAME))
    tool = placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, robot.tool_length]))
    frame = model.addFrame(pin.Frame("tool", parent, tool, pin.FrameType.OP_FRAME))
    return model, frame


class UR5eKinematics:
    """Forward kinematics, Jacobians and IK of the UR5e with its vertical tool.

    Parameters
    ----------
    robot : RobotConfig
        Base placement, tool length, limits and IK settings.
    """

    def __init__(self, robot: RobotConfig | None = None) -> None:
        self.robot = robot or RobotConfig()
        self.model, self.tool_frame = build_model(self.robot)
        self.data = self.model.createData()
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()

    def tool_pose(self, q: np.ndarray) -> pin.SE3:
        """Tool-bottom pose in the box frame for joints ``q`` (6,) [rad]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=np.float64))
        return pin.SE3(self.data.oMf[self.tool_frame])

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        """Tool-bottom position (3,) [m] in the box frame."""
        return self.tool_pose(q).translation.copy()

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """Positions (8, 3) [m] of the DH frames 0-6 (base ... flange) and the tool bottom."""
        tool = self.tool_pose(q).translation
        flange = self.data.oMf[self.model.getFrameId("flange")].translation
        # joint j's frame has the origin of DH frame j-1
        origins = [self.data.oMi[j].translation for j in range(1, 7)]
        return np.array([*origins, flange, tool])

    def link_capsules(self, q: np.ndarray) -> np.ndarray:
        """``(6, 7)`` capsules ``[ax, ay, az, bx, by, bz, radius]`` [m] of the six links at
        joints ``q``: from each DH frame's origin to the next, the MuJoCo model's link geoms
        (radii :data:`~sandshape.robot.mujoco_model.LINK_RADII`); the tool is not among them."""
        from sandshape.robot.mujoco_model import LINK_RADII

        origins = self.joint_origins(q)[:7]
        return np.column_stack([origins[:-1], origins[1:], LINK_RADII])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Tool Jacobian (6, 6): linear velocity of the tool bottom and angular velocity, both in
        box-frame axes, per joint velocity."""
        q = np.asarray(q, dtype=np.float64)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(
            self.model, self.data, self.tool_frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).copy()

    def tilt(self, q: np.ndarray) -> float:
        """Angle [rad] between the tool axis and the downward vertical."""
        axis = self.tool_pose(q).rotation[:, 2]
        return float(np.arctan2(np.hypot(axis[0], axis[1]), -axis[2]))

    def _solve(self, target: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, float]:
        """DLS iterations from ``q``; returns the joints and the final 6-D error norm."""
        cfg = self.robot
        lam2 = cfg.ik_damping**2
        error = np.inf
        for _ in range(cfg.ik_max_iter):
            pose = self.tool_pose(q)
            err = np.concatenate([target - pose.translation, pin.log3(TOOL_DOWN @ pose.rotation.T)])
            error = float(np.linalg.norm(err))
            if error < cfg.ik_tol:
                break
            jac = self.jacobian(q)
            step = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(6), err)
            # a bounded step keeps far targets from throwing the arm onto another branch
            step *= min(1.0, MAX_IK_STEP / max(np.abs(step).max(), 1e-300))
            q = np.clip(q + step, self.lower, self.upper)
        return q, error

    def ik(self, target: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
        """Joints [rad] that put the tool bottom at ``target`` (3,) [m] with the tool vertical.

        Damped least squares on the 6-D pose error (position, and the orientation error to
        :data:`TOOL_DOWN`), within the joint position limits, from ``seed`` (default
        ``robot.home``), then from ``home`` if the seed fails. Starting from the previous
        solution keeps consecutive solutions on one branch.

        Raises
        ------
        UnreachableError
            If no seed converges to ``robot.ik_tol`` (position [m] and orientation [rad]).
        """
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (3,) or not np.isfinite(target).all():
            raise UnreachableError(f"a tool position must be 3 finite numbers, got {target}")
        home = np.asarray(self.robot.home, dtype=np.float64)
        seeds = [home] if seed is None else [np.asarray(seed, dtype=np.float64), home]
        best = np.inf
        for start in seeds:
            q, error = self._solve(target, start.copy())
            if error < max(self.robot.ik_tol * 10, 1e-8):
                return q
            best = min(best, error)
        x, y, z = target
        raise UnreachableError(
            f"tool position ({x:.3f}, {y:.3f}, {z:.3f}) m (box frame) is out of the UR5e's "
            f"reach with the tool vertical (IK error {best * 1000:.1f} mm/mrad)"
        )
