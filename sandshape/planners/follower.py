"""Drive the end-effector through waypoints: at most ``max_delta`` per axis and step."""

from __future__ import annotations

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.observations import denormalise_position

REACHED_TOL = 1e-4
"""A waypoint closer than this [m] (per axis) counts as reached."""


def steps_to_follow(waypoints: np.ndarray, start: np.ndarray, max_delta: float) -> int:
    """Steps the follower needs from ``start`` through ``waypoints`` ``(K, 3)`` [m]."""
    path = np.vstack([start[None], waypoints])
    longest_axis = np.abs(np.diff(path, axis=0)).max(axis=1)
    return int(np.ceil(longest_axis / max_delta - 1e-9).sum())


class WaypointFollower:
    """Batched waypoint follower for B plans of different lengths.

    Parameters
    ----------
    plans : list of numpy.ndarray
        One ``(K_b, 3)`` waypoint array per episode [m].
    config : EnvConfig
        Action scale and workspace.
    """

    def __init__(self, plans: list[np.ndarray], config: EnvConfig) -> None:
        self.config = config
        longest = max((len(p) for p in plans), default=0)
        self.waypoints = np.zeros((len(plans), max(longest, 1), 3))
        self.counts = np.array([len(p) for p in plans], dtype=np.int64)
        for b, plan in enumerate(plans):
            self.waypoints[b, : len(plan)] = plan
        self.next = np.zeros(len(plans), dtype=np.int64)

    @property
    def done(self) -> np.ndarray:
        """``(B,)`` bool: every waypoint reached."""
        return self.next >= self.counts

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Actions ``(B, 3)`` towards each episode's next waypoint; zero once a plan is done."""
        pos = denormalise_position(obs["ee_pos"], self.config)
        rows = np.arange(len(self.counts))
        target = self.waypoints[rows, np.minimum(self.next, self.counts - 1)]
        reached = (np.abs(target - pos) < REACHED_TOL).all(axis=1) & ~self.done
        self.next += reached
        target = self.waypoints[rows, np.minimum(self.next, self.counts - 1)]
        action = np.clip((target - pos) / self.config.max_delta, -1.0, 1.0)
        action[self.done] = 0.0
        return action
