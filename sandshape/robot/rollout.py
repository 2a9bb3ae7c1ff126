"""Drive sand boxes through waypoint plans with any embodiment (the arm or the point tool).

Until the environment takes an embodiment, this is how the arm runs B-CPP plans end to end. The
rule is the environment's waypoint follower: every step commands the next waypoint, at most
``max_delta`` per axis away from the tool's actual position and clipped to the workspace, and a
waypoint counts as reached within ``REACHED_TOL`` per axis. (The follower itself lives a layer
above, in ``sandshape.planners``, so it is restated here rather than imported.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.observations import denormalise_position, normalise_position
from sandshape.sim import SandSim

REACHED_TOL = 1e-4
"""A waypoint closer than this [m] per axis counts as reached (as the environment's follower)."""


def steps_to_follow(waypoints: np.ndarray, start: np.ndarray, max_delta: float) -> int:
    """Steps the point tool needs from ``start`` through ``waypoints`` ``(K, 3)`` [m]."""
    path = np.vstack([start[None], waypoints])
    return int(np.ceil(np.abs(np.diff(path, axis=0)).max(axis=1) / max_delta - 1e-9).sum())


class PointTool:
    """The kinematic end-effector behind the same seam: the tool goes exactly where commanded."""

    def __init__(self, env_config: EnvConfig, batch_size: int) -> None:
        self.batch_size = batch_size

    def reset(self, sim: SandSim, start: np.ndarray, index: np.ndarray) -> np.ndarray:
        position = np.nan_to_num(sim.tool_pos, nan=0.0)
        position[index] = start
        sim.step(position)
        return np.asarray(start, dtype=np.float64).copy()

    def move(self, sim: SandSim, target: np.ndarray) -> np.ndarray:
        sim.step(target)
        return sim.tool_pos

    def info(self) -> dict[str, np.ndarray]:
        return {"tracking_error_m": np.zeros(self.batch_size)}


@dataclass(frozen=True)
class PlanRollout:
    """How B plans ran.

    Attributes
    ----------
    final : numpy.ndarray
        ``(B, H, W)`` heights when each plan was done (or at the step cap) [m].
    in_sand : numpy.ndarray
        ``(B, T)`` bool, tool immersed after each step (False after a plan is done).
    steps : numpy.ndarray
        ``(B,)`` steps until each plan's last waypoint was reached (the cap if never).
    expected_steps : numpy.ndarray
        ``(B,)`` steps the point tool needs (the plan length).
    tracking_error : numpy.ndarray
        ``(B, T)`` distance from the command to the tool after each step [m].
    wall_time_s : float
        Time the loop took [s].
    """

    final: np.ndarray
    in_sand: np.ndarray
    steps: np.ndarray
    expected_steps: np.ndarray
    tracking_error: np.ndarray
    wall_time_s: float

    @property
    def env_steps(self) -> int:
        """Environment steps run (all boxes)."""
        return int(self.steps.sum())


def follow_plans(
    embodiment,
    env_config: EnvConfig,
    plans: list[np.ndarray],
    starts: np.ndarray,
    slack: float = 3.0,
) -> PlanRollout:
    """Run one waypoint plan per box until every plan is done or ``slack`` times its length.

    Parameters
    ----------
    embodiment : Embodiment
        ``reset(sim, start, index)``, ``move(sim, target)``, ``info()``; its batch size is
        ``len(plans)``.
    env_config : EnvConfig
        Sand box, workspace and action scale.
    plans : list of numpy.ndarray
        ``(K_b, 3)`` tool waypoints per box [m].
    starts : numpy.ndarray
        ``(B, 3)`` tool starts [m].
    slack : float
        Step cap as a multiple of each plan's length (the arm lags behind its commands).
    """
    started = time.perf_counter()
    n = len(plans)
    sim = SandSim(env_config.sand, batch_size=n)
    low, high = np.asarray(env_config.workspace_low), np.asarray(env_config.workspace_high)
    position = embodiment.reset(sim, np.clip(starts, low, high), np.arange(n))
    counts = np.array([len(p) for p in plans])
    padded = np.zeros((n, max(int(counts.max(initial=0)), 1), 3))
    for b, plan in enumerate(plans):
        padded[b, : len(plan)] = plan
    following = np.zeros(n, dtype=np.int64)
    rows = np.arange(n)
    expected = np.array(
        [steps_to_follow(p, s, env_config.max_delta) for p, s in zip(plans, starts, strict=True)]
    )
    cap = np.ceil(expected * slack).astype(np.int64) + 1
    longest = int(cap.max(initial=0))
    in_sand = np.zeros((n, longest), dtype=bool)
    error = np.zeros((n, longest))
    steps = np.zeros(n, dtype=np.int64)
    final = sim.heights.copy()
    running = np.ones(n, dtype=bool)
    delta = env_config.max_delta
    for t in range(longest):
        # the follower sees the position through the (float32) observation, as in the env
        observed = normalise_position(position, env_config).astype(np.float32)
        seen = denormalise_position(observed, env_config)
        waypoint = padded[rows, np.minimum(following, counts - 1)]
        following += (np.abs(waypoint - seen) < REACHED_TOL).all(axis=1) & (following < counts)
        done = following >= counts
        waypoint = padded[rows, np.minimum(following, counts - 1)]
        step = np.clip((waypoint - seen) / delta, -1.0, 1.0) * delta
        stopped = running & (done | (t >= cap))
        running &= ~stopped
        steps[stopped] = t
        final[stopped] = sim.heights[stopped]
        if not running.any():
            break
        step[~running] = 0.0
        target = np.clip(position + step, low, high)
        position = embodiment.move(sim, target)
        in_sand[:, t] = sim.immersed() & running
        error[:, t] = embodiment.info()["tracking_error_m"]
    final[running] = sim.heights[running]
    steps[running] = longest
    return PlanRollout(final, in_sand, steps, expected, error, time.perf_counter() - started)
