"""Stream a sandshape joint trajectory to a real UR5e with ur_rtde's servoJ (an example).

sandshape does not depend on ``ur_rtde`` (``pip install ur_rtde``); this script shows how the
files of ``sandshape plan GOAL --trajectory traj.csv`` map onto its interface:

- ``traj.csv`` has one row per ``sample_period_s`` of ``traj.json`` (0.002 s = the UR's 500 Hz
  control loop): ``t`` [s], ``q1..q6`` [rad] in the UR's joint order (base, shoulder, elbow,
  wrist 1, wrist 2, wrist 3), then velocities and accelerations. Each row's ``q1..q6`` is one
  ``servoJ(q, speed, acceleration, dt, lookahead_time, gain)`` call with ``dt`` the sample
  period; ``speed`` and ``acceleration`` are ignored by servoJ but must be passed.
- The first row is at rest: move there with ``moveJ`` first, slowly.
- ``traj.json`` records the robot placement the plan assumed (``robot.base_position``,
  ``robot.base_yaw``: the DH base frame in the sand box's frame, box corner on its floor) and
  the tool (15 cm, pointing down). The real box must stand where the JSON says, or the plan must
  be made for the real placement (``RobotConfig``). UR's controller shows poses in its Base
  frame, which is the DH frame 0 (ROS ``base_link`` is the one turned by pi); joint angles need
  no change.
- Every sample is within the limits in ``traj.json`` (checked again on reading). Run
  ``sandshape execute traj.csv --dry-run`` first: it replays the file in simulation.

Usage (``--robot-ip`` streams to the robot; without it the script only prints what it would
send)::

    python examples/ur_rtde_servoj.py traj.csv [--robot-ip 192.168.1.10]
"""

from __future__ import annotations

import argparse

from sandshape.robot.trajectory import read_trajectory

LOOKAHEAD_TIME = 0.1
"""servoJ look-ahead [s] (0.03-0.2): smooths the trajectory on the robot."""
GAIN = 300
"""servoJ proportional gain (100-2000)."""
MOVEJ_SPEED, MOVEJ_ACCEL = 0.2, 0.5
"""Joint speed [rad/s] and acceleration [rad/s^2] of the approach to the first sample."""


def stream(path: str, robot_ip: str | None) -> None:
    traj = read_trajectory(path)
    dt = traj.sample_period
    print(
        f"{len(traj.time)} samples, {traj.duration:.2f} s at {1 / dt:.0f} Hz; "
        f"base at {traj.robot.base_position} m, yaw {traj.robot.base_yaw:.4f} rad (box frame)"
    )
    if robot_ip is None:
        for q in traj.position[:3]:
            print("servoJ(" + ", ".join(f"{v:.6f}" for v in q) + f"; dt={dt})")
        print("... (pass --robot-ip to stream)")
        return
    import rtde_control  # ur_rtde, only needed here

    control = rtde_control.RTDEControlInterface(robot_ip)
    try:
        control.moveJ(traj.position[0].tolist(), MOVEJ_SPEED, MOVEJ_ACCEL)
        for q in traj.position:
            start = control.initPeriod()
            control.servoJ(q.tolist(), 0.0, 0.0, dt, LOOKAHEAD_TIME, GAIN)
            control.waitPeriod(start)
        control.servoStop()
    finally:
        control.stopScript()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trajectory", help="traj.csv written by sandshape (traj.json beside it)")
    parser.add_argument("--robot-ip", default=None, help="stream to this UR5e (ur_rtde)")
    args = parser.parse_args()
    stream(args.trajectory, args.robot_ip)


if __name__ == "__main__":
    main()
