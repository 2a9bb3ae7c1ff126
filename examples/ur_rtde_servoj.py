"""Stream a sandshape joint trajectory to a real UR5e with ur_rtde's servoJ, safely (an example).

Untried on hardware: this script was tested against a recording stand-in for ur_rtde's
``RTDEControlInterface`` / ``RTDEReceiveInterface`` (``tests/robot/test_servoj_example.py``),
not on a real arm. Read docs/robot.md ("First run") before using it, keep a hand on the
emergency stop, and start with ``--speed-scale 0.25``.

sandshape does not depend on ``ur_rtde`` (``pip install ur_rtde``). The files of
``sandshape plan GOAL --trajectory traj.csv --registration registration.json`` map onto servoJ:

- ``traj.csv`` has one row per ``sample_period_s`` of ``traj.json`` (0.002 s = the UR's 500 Hz
  control loop): ``t`` [s], ``q1..q6`` [rad] in the UR's joint order (base, shoulder, elbow,
  wrist 1, wrist 2, wrist 3), then velocities and accelerations. Each row's ``q1..q6`` is one
  ``servoJ(q, speed, acceleration, dt, lookahead_time, gain)`` call.
- ``traj.json`` records the robot placement the plan assumed (``robot.base_position``,
  ``robot.base_yaw``: the DH base frame, which is the controller's Base frame, in the sand
  box's frame) and the tool. ROS ``base_link`` is the Base frame turned by pi; joint angles
  need no change.
- Every sample is checked again on reading against the UR5e model's limits (not the file's),
  including the joint steps between samples. Run ``sandshape execute traj.csv --dry-run``
  first: it replays the file in simulation and fails on tracking, torque or clearance.

What this script does on the arm, in order:

1. Sets the TCP (tool bottom: ``tool_length`` along the flange's z) and the payload (the tool's
   mass, centre of mass half-way down it).
2. Reads the arm's joints and compares them with the first sample: the largest joint distance
   and the tool's distance are printed; beyond ``MAX_START_DISTANCE`` it refuses (another IK
   branch or a joint a full turn away), otherwise it asks for confirmation before a slow
   ``moveJ`` there.
3. Streams the samples with servoJ at ``--speed-scale`` of the planned speed (each sample held
   ``dt / speed_scale``), checking the protective and emergency stop every ``CHECK_EVERY``
   samples: a stop ends the stream with ``servoStop``.
4. Holds the last sample for the look-ahead time (plus a margin), so the arm arrives where the
   plan ends instead of stopping ``LOOKAHEAD_TIME`` behind it, then ``servoStop`` and
   ``stopScript``, also after an error or Ctrl-C.

Usage (``--robot-ip`` streams to the robot; without it the script only prints what it would
send)::

    python examples/ur_rtde_servoj.py traj.csv [--robot-ip 192.168.1.10] [--speed-scale 0.25]
"""

from __future__ import annotations

import argparse
import time

from sandshape.robot.hardware import (  # noqa: F401 (the safety settings, shown to readers)
    CHECK_EVERY,
    LOOKAHEAD_TIME,
    MAX_START_DISTANCE,
    StoppedError,
    stream_to_arm,
)
from sandshape.robot.trajectory import read_trajectory


def stream(path: str, robot_ip: str | None, speed_scale: float) -> None:
    traj = read_trajectory(path)
    dt = traj.sample_period
    print(
        f"{len(traj.time)} samples, {traj.duration / speed_scale:.2f} s at {1 / dt:.0f} Hz "
        f"(speed x{speed_scale:g}); base at {traj.robot.base_position} m, yaw "
        f"{traj.robot.base_yaw:.4f} rad (box frame)"
    )
    if robot_ip is None:
        for q in traj.position[:3]:
            print("servoJ(" + ", ".join(f"{v:.6f}" for v in q) + f"; dt={dt / speed_scale})")
        print("... (pass --robot-ip to stream)")
        return
    import rtde_control  # ur_rtde, only needed here
    import rtde_receive

    control = rtde_control.RTDEControlInterface(robot_ip)
    receive = rtde_receive.RTDEReceiveInterface(robot_ip)
    started = time.monotonic()
    stream_to_arm(traj, control, receive, speed_scale)
    print(f"streamed in {time.monotonic() - started:.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trajectory", help="traj.csv written by sandshape (traj.json beside it)")
    parser.add_argument("--robot-ip", default=None, help="stream to this UR5e (ur_rtde)")
    parser.add_argument(
        "--speed-scale", type=float, default=0.25,
        help="fraction of the planned speed (default 0.25: a first run; 1 = as planned)",
    )  # fmt: skip
    args = parser.parse_args()
    stream(args.trajectory, args.robot_ip, args.speed_scale)


if __name__ == "__main__":
    main()
