"""How fast the UR5e arm runs episodes against the kinematic point tool, in one process.

Runs B-CPP on the first ``--episodes`` paired episodes of the shipped test goals twice, batched:
once with the point tool (the tool goes where commanded) and once through the simulated UR5e
(operational-space control at 20 Hz on MuJoCo physics, the tool's actual pose driving the sand
at every tick). Prints wall time, environment steps per second, the arm's slowdown, the mean
tracking error and the Height Diff of both. Target: 100 arm episodes in under a minute.

    python benchmarks/robot_speed.py [--episodes 100] [--batch-size 50]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.episodes import paired_episode, placed_goal
from sandshape.evaluate import metrics
from sandshape.goals import default_goal_set_path, goal_mask, load_goal_set
from sandshape.planners import plan_bcpp
from sandshape.robot.embodiment import UR5eEmbodiment
from sandshape.robot.rollout import PointTool, follow_plans


def run(make, env, goals, episodes: np.ndarray, batch: int) -> dict[str, float]:
    """All episodes in batches with one embodiment kind; totals and means."""
    steps = wall = 0.0
    diffs, errors = [], []
    for first in range(0, len(episodes), batch):
        part = episodes[first : first + batch]
        specs = [paired_episode(0, int(k), len(goals), env) for k in part]
        placed = np.stack([placed_goal(goals, s, env) for s in specs])
        masks = goal_mask(placed, env.sand.h0)
        starts = np.stack([s.ee_start for s in specs])
        plans = [
            plan_bcpp(goal, mask, start, env.sand).waypoints
            for goal, mask, start in zip(placed, masks, starts, strict=True)
        ]
        result = follow_plans(make(env, len(part)), env, plans, starts)
        steps += result.env_steps
        wall += result.wall_time_s
        diffs.append(metrics.height_diff_mm(placed, result.final, masks))
        running = np.arange(result.tracking_error.shape[1])[None] < result.steps[:, None]
        errors.append(result.tracking_error[running])
    return {
        "wall_s": wall,
        "steps": steps,
        "steps_per_s": steps / wall,
        "height_diff_mm": float(np.concatenate(diffs).mean()),
        "tracking_mm": float(np.concatenate(errors).mean() * 1000),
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
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--batch-size", type=int, default=50)
    args = parser.parse_args()
    env = EnvConfig()
    goals = load_goal_set(default_goal_set_path("test"))
    episodes = np.arange(args.episodes)
    run(PointTool, env, goals, episodes[:2], 2)  # compile the sand kernels
    point = run(PointTool, env, goals, episodes, args.batch_size)
    arm = run(UR5eEmbodiment, env, goals, episodes, args.batch_size)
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
