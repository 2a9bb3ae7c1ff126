"""The batched shaping dynamics that the Gymnasium env, the VecEnv and the harness all share.

One :class:`ShapingCore` advances B independent episodes with a single simulator call per step:
kinematic end-effector, goal bookkeeping, observations and rewards, all as (B, ...) arrays.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from sandshape.env import rewards as rw
from sandshape.env.config import EnvConfig, HeightSourceKind
from sandshape.env.observations import build_observation
from sandshape.goals import goal_mask as compute_goal_mask
from sandshape.sim import SandSim

HeightSource = Callable[[SandSim], np.ndarray]
"""Maps the simulator to the observed heights ``(B, H, W)`` [m]."""


def privileged_heights(sim: SandSim) -> np.ndarray:
    """``H^P``: the simulator's own heights."""
    return sim.heights


def make_height_source(kind: HeightSourceKind) -> HeightSource:
    """The height source for ``kind``."""
    sources = {HeightSourceKind.PRIVILEGED: privileged_heights}
    return sources[HeightSourceKind(kind)]


class ShapingCore:
    """B shaping episodes advanced together.

    Parameters
    ----------
    config : EnvConfig
        Episode, action and reward settings.
    batch_size : int
        Number of boxes B.
    height_source : callable, optional
        Observed heights from the simulator; default from ``config.height_source``.
    """

    def __init__(
        self, config: EnvConfig, batch_size: int, height_source: HeightSource | None = None
    ) -> None:
        self.config = config
        self.batch_size = batch_size
        self.sim = SandSim(config.sand, batch_size=batch_size)
        self.height_source = height_source or make_height_source(config.height_source)
        rows, cols = config.sand.grid_shape
        shape = (batch_size, rows, cols)
        self.goal = np.full(shape, config.sand.h0)
        self.goal_mask = np.zeros(shape, dtype=bool)
        self._goal_points = np.zeros((*shape, 3))
        self.ee_pos = np.zeros((batch_size, 3))
        self.ee_prev = np.zeros((batch_size, 3))
        self.steps = np.zeros(batch_size, dtype=np.int64)
        self._low = np.asarray(config.workspace_low)
        self._high = np.asarray(config.workspace_high)
        zeros = np.zeros(batch_size)
        self.rewards = rw.RewardState.start(zeros, zeros)

    # -- episodes ----------------------------------------------------------------------------
    def reset(
        self, goals: np.ndarray, ee_start: np.ndarray, index: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Start episodes ``index`` (all when None) on flat sand.

        Parameters
        ----------
        goals : numpy.ndarray
            ``(n, H, W)`` placed goal heights [m].
        ee_start : numpy.ndarray
            ``(n, 3)`` end-effector starts [m]; clipped to the workspace.
        index : numpy.ndarray, optional
            Batch items to restart.

        Returns
        -------
        dict
            The observation of the whole batch.
        """
        index = np.arange(self.batch_size) if index is None else np.asarray(index)
        h0 = self.config.sand.h0
        self.goal[index] = goals
        self.goal_mask[index] = compute_goal_mask(goals, h0)
        self._goal_points[index] = rw.goal_area_points(self.goal[index], self.config.sand.cell_size)
        start = np.clip(ee_start, self._low, self._high)
        self.ee_pos[index] = start
        self.ee_prev[index] = start
        self.steps[index] = 0
        self.sim.reset(env_indices=index)
        # The simulator places a freshly reset tool without sweeping; the others stay put.
        self.sim.step(self.ee_pos)
        heights = self.sim.heights
        d_hat = rw.shaping_distance(self.goal[index], heights[index], h0)
        d_out = rw.outside_distance(self.goal[index], heights[index], self.goal_mask[index])
        self.rewards.restart(index, d_hat, d_out)
        return self.observe()

    def step(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Apply actions ``(B, 3)`` in [-1, 1] to every box.

        Returns
        -------
        obs : dict
            Batched observation.
        reward : numpy.ndarray
            ``(B,)`` total rewards.
        truncated : numpy.ndarray
            ``(B,)`` bool, True where the horizon is reached.
        info : dict
            ``(B,)`` arrays: each reward term, ``d_hat_mm``, ``d_hat_outside_mm``,
            ``distance_to_goal_m``, ``in_sand`` (bottom at or below a footprint cell's surface),
            ``immersed`` (bottom below the sand in or around the footprint).
        """
        actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        self.ee_prev = self.ee_pos.copy()
        self.ee_pos = np.clip(self.ee_pos + actions * self.config.max_delta, self._low, self._high)
        self.sim.step(self.ee_pos)
        self.steps += 1
        reward, info = self._reward()
        truncated = self.steps >= self.config.max_steps
        return self.observe(), reward, truncated, info

    # -- observation and reward --------------------------------------------------------------
    def observe(self) -> dict[str, np.ndarray]:
        """The normalised observation of every box."""
        return build_observation(
            self.ee_pos,
            self.ee_prev,
            self.goal,
            self.height_source(self.sim),
            self.sim.tool_mask(),
            self.goal_mask,
            self.config,
        )

    def _reward(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        cfg, sand = self.config.reward, self.config.sand
        heights = self.sim.heights
        d_hat = rw.shaping_distance(self.goal, heights, sand.h0)
        d_out = rw.outside_distance(self.goal, heights, self.goal_mask)
        shaping = rw.shaping_reward(cfg, self.rewards, d_hat, d_out)
        distance = rw.distance_to_goal_area(self.ee_pos, self._goal_points, self.goal_mask)
        inside = rw.over_goal_area(self.ee_pos, self.goal_mask, sand.cell_size)
        movement = rw.movement_reward(distance, inside, cfg.alpha_m)
        if not cfg.movement:
            movement = np.zeros_like(movement)
        info = {
            "reward_shaping": shaping,
            "reward_movement": movement,
            "d_hat_mm": d_hat,
            "d_hat_outside_mm": d_out,
            "distance_to_goal_m": distance,
            "in_sand": self.sim.in_sand(),
            "immersed": self.sim.immersed(),
        }
        return shaping + movement, info
