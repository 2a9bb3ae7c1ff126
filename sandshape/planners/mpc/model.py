"""The planner's model: candidate action sequences rolled out in copies of the true boxes.

Each candidate is scored by what it would leave behind if the tool lifted straight out after
its last step: the environment's shaping distance, rescaled to the goal area, plus weighted
damage outside the goal and a cost per step up to the last one in the sand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env import rewards as rw
from sandshape.env.config import EnvConfig
from sandshape.env.execution import SAND_EXIT_STEPS, has_exited
from sandshape.episodes.strategy import LIFT
from sandshape.sim import SandSim, SimState


@dataclass(frozen=True)
class Workspace:
    """Where the planner lets the tool go, per box ``(n, 3)`` [m].

    ``x, y`` keep the whole footprint inside the box; ``z`` runs from ``overdig`` below the
    deepest goal height (deeper only digs damage; a little deeper pays, because trench walls
    slide back into the cut) up to the environment's workspace top.
    """

    low: np.ndarray
    high: np.ndarray

    @classmethod
    def of(
        cls, goals: np.ndarray, masks: np.ndarray, config: EnvConfig, overdig: float
    ) -> Workspace:
        sand = config.sand
        n = goals.shape[0]
        half = np.asarray(sand.tool_size) / 2
        box = np.asarray(sand.box_size)
        deepest = np.where(masks, goals, sand.h0).min(axis=(1, 2))
        low = np.column_stack([np.full((n, 2), half), np.maximum(deepest - overdig, 0.0)])
        high = np.column_stack(
            [np.broadcast_to(box - half, (n, 2)), np.full(n, config.workspace_height)]
        )
        return cls(low, high)

    def take(self, index: np.ndarray) -> Workspace:
        return Workspace(self.low[index], self.high[index])


def goal_area_error_mm(
    goals: np.ndarray, heights: np.ndarray, masks: np.ndarray, h0: float
) -> np.ndarray:
    """The shaping distance ``d_hat`` of the environment rescaled to the goal area [mm], ``(n,)``.

    ``d_hat`` is a mean over all cells; times ``cells / goal cells`` it reads like Height Diff
    (piles above the flat bed inside the goal count as the bed, dips outside count too).
    """
    cells = goals.shape[1] * goals.shape[2]
    scale = cells / np.maximum(masks.sum(axis=(1, 2)), 1)
    return rw.shaping_distance(goals, heights, h0) * scale


class RolloutModel:
    """Rolls out ``K`` candidate sequences for each of ``n`` boxes in one simulator of ``n * K``.

    Parameters
    ----------
    config : EnvConfig
        The planner's nominal environment (its sand model, action scale and workspace).
    outside_weight : float
        Weight of the outside damage (mean ``|h_g - h_c|`` outside the goal) in the cost.
    step_cost_mm : float
        Cost per step up to the last one in the sand [mm of goal-area error].
    """

    def __init__(self, config: EnvConfig, outside_weight: float, step_cost_mm: float) -> None:
        self.config = config
        self.outside_weight = outside_weight
        self.step_cost_mm = step_cost_mm
        self._sim: SandSim | None = None

    def _simulator(self, size: int) -> SandSim:
        # one simulator at a time: its scratch arrays are tens of MB for large batches
        if self._sim is None or self._sim.batch_size != size:
            self._sim = SandSim(self.config.sand, batch_size=size)
        return self._sim

    def costs(
        self,
        state: SimState,
        pos: np.ndarray,
        actions: np.ndarray,
        goals: np.ndarray,
        masks: np.ndarray,
        workspace: Workspace,
        out_steps: np.ndarray,
        entered: np.ndarray,
    ) -> np.ndarray:
        """Cost of every candidate, ``(n, K)``.

        A candidate that stays out of the sand for ``SAND_EXIT_STEPS - 1`` steps after having
        been in has ended its work (the planner's own rule, one step before a return would
        count as a re-entry): from then on it lifts straight out.

        Parameters
        ----------
        state : SimState
            The ``n`` boxes to plan for, as they are now.
        pos : numpy.ndarray
            ``(n, 3)`` tool positions now [m].
        actions : numpy.ndarray
            ``(n, K, T, 3)`` candidate actions in [-1, 1].
        goals, masks : numpy.ndarray
            ``(n, H, W)`` goal heights [m] and goal areas.
        workspace : Workspace
            Bounds of the ``n`` boxes.
        out_steps : numpy.ndarray
            ``(n,)`` consecutive steps each tool has been out of the sand until now.
        entered : numpy.ndarray
            ``(n,)`` bool, whether each tool has been in the sand since the episode began.
        """
        n, k, horizon, _ = actions.shape
        sim = self._simulator(n * k)
        sim.set_state(state, index=np.repeat(np.arange(n), k))
        low = np.repeat(workspace.low, k, axis=0)
        high = np.repeat(workspace.high, k, axis=0)
        flat = actions.reshape(n * k, horizon, 3)
        position = np.repeat(pos, k, axis=0)
        out = np.repeat(out_steps, k)
        inside = np.repeat(entered, k)
        done = has_exited(inside, out, SAND_EXIT_STEPS - 1)
        last_in_sand = np.zeros(n * k)
        for t in range(horizon):
            step = np.where(done[:, None], LIFT, flat[:, t])
            position = np.clip(position + step * self.config.max_delta, low, high)
            sim.step(position)
            in_sand = sim.immersed()
            inside |= in_sand
            out = np.where(in_sand, 0, out + 1)
            last_in_sand = np.where(in_sand & ~done, t + 1, last_in_sand)
            done |= has_exited(inside, out, SAND_EXIT_STEPS - 1)
        # what stays if the tool leaves now: one straight lift to the top of the workspace
        position[:, 2] = high[:, 2]
        sim.step(position)
        heights = sim.heights
        goal_rep = np.repeat(goals, k, axis=0)
        mask_rep = np.repeat(masks, k, axis=0)
        cost = goal_area_error_mm(goal_rep, heights, mask_rep, self.config.sand.h0)
        if self.outside_weight > 0:
            cost += self.outside_weight * rw.outside_distance(goal_rep, heights, mask_rep)
        cost += self.step_cost_mm * last_in_sand
        return cost.reshape(n, k)
