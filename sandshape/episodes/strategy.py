"""The one interface every strategy implements, so every rollout treats them all alike."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Protocol, runtime_checkable

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.sim import SandConfig, SimState

LIFT = np.array([0.0, 0.0, 1.0])
"""The lift-out action: straight up at full speed (a planner's action once its work is done)."""


def lift_actions(ee_pos_norm: np.ndarray, env: EnvConfig) -> np.ndarray:
    """``(B, 3)`` lift-out actions from normalised tool positions: straight up, at most one
    full step, to the top of the workspace (as the MPC planner lifts once it has stopped)."""
    from sandshape.env.observations import denormalise_position

    z = denormalise_position(ee_pos_norm, env)[:, 2]
    lift = np.clip((env.workspace_height - z) / env.max_delta, 0.0, 1.0)
    return LIFT[None, :] * lift[:, None]


@dataclass(frozen=True)
class EpisodeBatch:
    """What a strategy is told about B episodes when they start.

    Attributes
    ----------
    goals : numpy.ndarray
        ``(B, H, W)`` placed goal heights [m].
    goal_masks : numpy.ndarray
        ``(B, H, W)`` bool goal areas.
    ee_start : numpy.ndarray
        ``(B, 3)`` end-effector starts [m] (after :meth:`Strategy.start_positions`).
    config : EnvConfig
        The environment's settings.
    rngs : tuple of numpy.random.Generator
        One generator per episode, derived from (seed, episode, method).
    """

    goals: np.ndarray
    goal_masks: np.ndarray
    ee_start: np.ndarray
    config: EnvConfig
    rngs: tuple[np.random.Generator, ...]

    @property
    def size(self) -> int:
        return self.goals.shape[0]

    def with_start(self, ee_start: np.ndarray) -> EpisodeBatch:
        return replace(self, ee_start=np.asarray(ee_start, dtype=np.float64))


@dataclass(frozen=True)
class PlanTable:
    """How ``sandshape plan`` prints a plan: a table and the counts of its summary line.

    Attributes
    ----------
    title : str
        The table's title, e.g. ``"B-CPP plan"`` (the command adds the goal's name).
    columns : tuple of str
        Column headings (with units).
    rows : tuple of tuple of str
        One row per part of the plan (e.g. a region), already formatted; may be empty.
    counts : tuple of (int, str)
        Counts that open the summary line, with singular nouns: ``((3, "region"),)`` prints
        "3 regions"; the command adds the waypoints, path length and expected steps.
    """

    title: str
    columns: tuple[str, ...] = ()
    rows: tuple[tuple[str, ...], ...] = ()
    counts: tuple[tuple[int, str], ...] = ()


@runtime_checkable
class Plan(Protocol):
    """What :meth:`Strategy.plan` returns: the whole path of one episode, decided up front.

    Positions are the tool's bottom centre in the box frame [m] (x along columns, y along
    rows, z above the floor). ``sandshape plan`` prints, writes, plots and times (as a UR5e
    trajectory) any plan through this interface alone.
    """

    start: np.ndarray
    """``(3,)`` where the tool starts [m]."""
    waypoints: np.ndarray
    """``(N, 3)`` the points the tool passes through, in order [m]."""

    @property
    def path_length(self) -> float:
        """Length of the path from the start through every waypoint [m]."""

    def expected_steps(self, max_delta: float) -> int:
        """Environment steps the plan takes at ``max_delta`` [m] per step."""

    def to_dict(self) -> dict:
        """A JSON-ready description (lists and numbers; metres, box frame) with at least
        ``start`` and ``waypoints``."""

    def table(self) -> PlanTable:
        """What ``sandshape plan`` prints of it."""


class Strategy(ABC):
    """A method that shapes sand: B-CPP, RAND, an RL policy, or a future planner.

    The harness calls :meth:`start_positions`, resets the environment there, calls
    :meth:`reset` with the first observation, then :meth:`act` every step for at most
    ``horizon[b]`` steps of episode ``b``; after each :meth:`act` it ends the episodes that
    :meth:`finished` reports (their length is the steps taken before that call). Before
    :meth:`reset` it hands every strategy a read-only handle on the true sand through
    :meth:`bind_sim`.

    A strategy built by name (see :mod:`sandshape.episodes.methods`) sets the
    class attribute ``config_class`` to a frozen dataclass whose fields all have defaults and
    accepts one instance of it: ``StrategyClass(config)``. Its fields are the method's
    command-line options (``--method name:field=value``).
    """

    name: str = "strategy"
    config_class: type | None = None
    demonstrates: bool = False
    """Whether the method can demonstrate for behaviour cloning (a planner that needs no
    trained policy)."""
    plans_ahead: bool = False
    """Whether the method plans a whole episode before it acts; then it overrides
    :meth:`plan`, and ``sandshape plan`` prints its plan without simulating."""

    def __init__(self) -> None:
        self.horizon = np.zeros(0, dtype=np.int64)

    def start_positions(self, batch: EpisodeBatch) -> np.ndarray:
        """Where the end-effector starts, ``(B, 3)`` [m]; by default the episodes' own start."""
        return batch.ee_start

    def bind_sim(self, get_state: Callable[[], SimState]) -> None:  # noqa: B027 (optional hook)
        """Receive ``get_state``: it returns a copied snapshot of the true boxes, never a handle
        that could change them. Strategies that plan on the sand keep it; by default ignored."""

    def bind_observed(  # noqa: B027 (optional hook)
        self, get_observed: Callable[[], tuple[np.ndarray, np.ndarray]]
    ) -> None:
        """Receive ``get_observed``: it returns copies of the latest observed heights ``(B, H,
        W)`` [m] and the measured tool positions ``(B, 3)`` [m]. By default ignored."""

    def plan(self, goal: np.ndarray, mask: np.ndarray, start: np.ndarray, sand: SandConfig) -> Plan:
        """The plan of one episode (only when :attr:`plans_ahead`).

        Parameters
        ----------
        goal : numpy.ndarray
            ``(H, W)`` goal heights [m].
        mask : numpy.ndarray
            ``(H, W)`` bool goal area.
        start : numpy.ndarray
            ``(3,)`` tool start [m].
        sand : SandConfig
            The box and its grid.
        """
        raise NotImplementedError(f"method {self.name!r} does not plan ahead")

    @abstractmethod
    def reset(self, batch: EpisodeBatch, obs: dict[str, np.ndarray]) -> None:
        """Prepare for B new episodes; must set ``self.horizon`` ``(B,)`` [steps]."""

    @abstractmethod
    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Actions ``(B, 3)`` in [-1, 1] for the batched observation ``obs``."""

    def finished(self) -> np.ndarray:
        """``(B,)`` bool: episodes the strategy has completed before their horizon, as judged
        by the latest :meth:`act` (whose actions for them are then not applied). By default
        none: every episode runs its whole ``horizon``."""
        return np.zeros(len(self.horizon), dtype=bool)


@runtime_checkable
class Teacher(Protocol):
    """A strategy that can label states another policy drives to: DAgger's expert.

    Besides the :class:`Strategy` interface (the recipe calls :meth:`Strategy.bind_sim`,
    :meth:`Strategy.bind_observed` and :meth:`Strategy.reset` as a rollout does), a teacher
    defines ``label``. Any registered method that does can teach
    (``sandshape train --recipe dagger --teacher NAME[:options]``); the MPC planner does
    (:meth:`~sandshape.planners.mpc.MpcStrategy.label`).
    """

    def label(
        self, obs: dict[str, np.ndarray], active: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The teacher's actions ``(B, 3)`` in [-1, 1] and stop decisions ``(B,)`` bool for the
        boxes ``active`` (``(B,)`` bool) in the states ``obs`` (whoever drove them there);
        called once per step, like :meth:`Strategy.act`. An inactive box's row is ignored."""
        ...
