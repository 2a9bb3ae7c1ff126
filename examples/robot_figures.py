"""Draw the README's robot pictures: the arm over the shaped sand and a plan's joint trajectory.

Plans B-CPP for an L goal, turns the plan into a jerk-limited UR5e trajectory, replays it
on the simulated arm over the sand, then writes ``docs/robot_arm.png`` (a MuJoCo render of the
arm over the dug sand when OpenGL is available, e.g. ``MUJOCO_GL=egl``, else the matplotlib view
of the kinematic chain), ``docs/robot_chain.png`` (always the matplotlib view) and
``docs/robot_trajectory.png`` (joint positions and velocities, limits drawn).

    MUJOCO_GL=egl python examples/robot_figures.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sandshape.errors import SandshapeError
from sandshape.goals import generate_goal
from sandshape.planners import plan_bcpp
from sandshape.robot.replay import replay
from sandshape.robot.trajectory import plan_trajectory
from sandshape.robot.viz import plot_arm, plot_trajectory, render_arm
from sandshape.sim import SandConfig

DOCS = Path(__file__).resolve().parents[1] / "docs"


def main() -> None:
    sand = SandConfig()
    goal = generate_goal("l", np.random.default_rng(5), sand)
    start = np.array([0.16, 0.16, 0.08])
    plan = plan_bcpp(goal.heights, goal.mask(), start, sand)
    traj = plan_trajectory(np.vstack([start[None], plan.waypoints]))
    result = replay(traj, sand)
    print(
        f"trajectory {traj.duration:.2f} s, worst waypoint miss "
        f"{result.waypoint_error.max() * 1000:.3f} mm"
    )
    q = traj.position[-1]
    plot_arm(q, DOCS / "robot_chain.png", sand=sand, tool_path=result.tool)
    try:
        render_arm(q, DOCS / "robot_arm.png", sand=sand, heights=result.heights)
        print("MuJoCo render written")
    except SandshapeError as err:
        print(f"{err}; drawing the kinematic chain instead")
        plot_arm(q, DOCS / "robot_arm.png", sand=sand, tool_path=result.tool)
    plot_trajectory(traj, DOCS / "robot_trajectory.png")


if __name__ == "__main__":
    main()
