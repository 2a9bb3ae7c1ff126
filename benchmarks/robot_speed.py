"""How fast the UR5e arm runs episodes against the kinematic point tool, in one process.

Runs B-CPP on the first ``--episodes`` paired episodes of the shipped test goals twice through
the evaluation harness, batched: once with the point tool (the tool goes where commanded) and
once through the simulated UR5e (operational-space control at 20 Hz on MuJoCo physics, the
tool's actual pose driving the sand at every tick). Prints wall time, environment steps per
second, the arm's slowdown, the mean tracking error and the Height Diff of both. Target: 100
arm episodes in under a minute.

    python benchmarks/robot_speed.py [--episodes 100] [--batch-size 50]
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.evaluate import EvalConfig, evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared command line beside this file

from paired import paired_episode_args  # noqa: E402


def run(robot: str, goals, episodes: int, batch: int) -> dict[str, float]:
    """B-CPP on the paired episodes through the evaluation harness with one embodiment."""
    env = EnvConfig(robot=robot)
    result = evaluate("bcpp", goals, EvalConfig(episodes=episodes, batch_size=batch), env)
    values = result.results["bcpp"].values
    wall = result.results["bcpp"].wall_time_s
    steps = float(values["steps"].sum())
    return {
        "wall_s": wall,
        "steps": steps,
        "steps_per_s": steps / wall,
        "height_diff_mm": float(values["height_diff_mm"].mean()),
        "tracking_mm": float(values["tracking_error_mm"].mean()),
    }


def tick_cost(batch: int, ticks: int = 40) -> float:
    """Seconds of one 20 Hz control tick (MuJoCo physics + controller) for ``batch`` arms."""
    from sandshape.robot.arm import ArmBatch
    from sandshape.robot.config import RobotConfig
    from sandshape.sim import SandConfig

    arm = ArmBatch(RobotConfig(), SandConfig(), batch)
    start = arm.place(np.arange(batch), np.tile([0.16, 0.16, 0.10], (batch, 1)))
    began = time.perf_counter()
    for k in range(ticks):
        arm.track_pose(start + [0.01 * (k % 2), 0.0, 0.0])
    return (time.perf_counter() - began) / ticks


def main() -> None:
    args, goals = paired_episode_args(__doc__.splitlines()[0])
    run("kinematic", goals, 2, 2)  # compile the sand kernels
    point = run("kinematic", goals, args.episodes, args.batch_size)
    arm = run("ur5e", goals, args.episodes, args.batch_size)
    print(
        f"load average {os.getloadavg()[0]:.2f}; B-CPP, {args.episodes} episodes, "
        f"B={args.batch_size}"
    )
    for name, r in (("point tool", point), ("UR5e arm", arm)):
        print(
            f"{name:10s}: {r['wall_s']:6.2f} s, {r['steps']:.0f} env steps, "
            f"{r['steps_per_s']:7.1f} env-steps/s, Height Diff {r['height_diff_mm']:.2f} mm, "
            f"tracking error {r['tracking_mm']:.3f} mm"
        )
    one, many = tick_cost(1), tick_cost(args.batch_size)
    print(
        f"one control tick (10 physics steps + controller): B=1 {one * 1000:.2f} ms, "
        f"B={args.batch_size} {many * 1000:.2f} ms ({many / args.batch_size * 1e6:.0f} us per arm)"
    )
    print(
        f"arm_s={arm['wall_s']:.2f} arm_steps_per_s={arm['steps_per_s']:.1f} "
        f"point_steps_per_s={point['steps_per_s']:.1f} "
        f"slowdown_per_step={point['steps_per_s'] / arm['steps_per_s']:.1f} "
        f"target_met={arm['wall_s'] < 60}"
    )


if __name__ == "__main__":
    main()
