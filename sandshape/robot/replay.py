"""Replay a joint trajectory on the simulated UR5e over the sand: ``sandshape execute --dry-run``.

The arm follows the trajectory's samples with a computed-torque joint controller (one MuJoCo step
per sample, as a UR's servo loop consumes one set point per period); at every control tick
(``1 / control_rate`` s) the tool's actual pose drives the sand simulator. Reports the tool's
tracking error against the planned tool path (forward kinematics of the samples), how far the
tool is from each waypoint at the time the plan rests there, and, given a goal, the shaping
metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sandshape.robot.arm import ArmBatch
from sandshape.robot.trajectory import JointTrajectory
from sandshape.sim import SandConfig, SandSim


@dataclass(frozen=True)
class ReplayResult:
    """What a replay did.

    Attributes
    ----------
    tool : numpy.ndarray
        ``(N, 3)`` actual tool positions at each sample [m].
    planned_tool : numpy.ndarray
        ``(N, 3)`` tool positions the samples command (forward kinematics) [m].
    waypoint_error : numpy.ndarray
        ``(K,)`` distance of the tool from each waypoint at its planned rest time [m].
    heights : numpy.ndarray
        ``(H, W)`` sand heights at the end [m].
    in_sand : numpy.ndarray
        ``(T,)`` bool per control tick: tool immersed in the sand.
    torque_saturated, joint_limit : bool
        Whether a motor saturated / a joint reached its limit during the replay.
    """

    tool: np.ndarray
    planned_tool: np.ndarray
    waypoint_error: np.ndarray
    heights: np.ndarray
    in_sand: np.ndarray
    torque_saturated: bool
    joint_limit: bool

    @property
    def tracking_error(self) -> np.ndarray:
        """``(N,)`` distance between the actual and the planned tool position [m]."""
        return np.linalg.norm(self.tool - self.planned_tool, axis=1)


def replay(
    traj: JointTrajectory, sand: SandConfig | None = None, heights: np.ndarray | None = None
) -> ReplayResult:
    """Run ``traj`` on one simulated arm over a sand box (flat at ``h0`` unless ``heights``)."""
    sand = sand or SandConfig()
    robot = replace(traj.robot, physics_dt=traj.sample_period)
    arm = ArmBatch(robot, sand, 1)
    sim = SandSim(sand, batch_size=1)
    sim.reset(heights)
    arm.set_joints(np.array([0]), traj.position[:1])
    sim.step(arm.tool_position)
    n = len(traj.time)
    tool = np.empty((n, 3))
    tool[0] = arm.tool_position[0]
    in_sand = []
    for k in range(1, n):
        arm.track_joints(
            traj.position[k : k + 1], traj.velocity[k : k + 1], traj.acceleration[k : k + 1]
        )
        tool[k] = arm.tool_position[0]
        if k % robot.substeps == 0 or k == n - 1:
            sim.step(tool[k : k + 1])
            in_sand.append(bool(sim.immersed()[0]))
    kin = arm.kinematics
    planned = np.array([kin.tool_position(q) for q in traj.position])
    at = np.clip(np.rint(traj.waypoint_times / traj.sample_period).astype(int), 0, n - 1)
    waypoint_error = np.linalg.norm(tool[at] - traj.waypoints, axis=1)
    return ReplayResult(
        tool,
        planned,
        waypoint_error,
        sim.heights[0].copy(),
        np.asarray(in_sand, dtype=bool),
        bool(arm.saturated[0]),
        bool(arm.at_limit[0]),
    )
