"""Residual policies: a learned correction added to a planner's action (residual RL).

A residual policy file names its base planner (a method spec such as
``bcpp:tool_depth=lowest``) and the scale of its correction. At run time the base planner
plans each episode as it would alone, and every step's action is

    clip(base(obs) + scale * correction(obs), -1, 1)

where ``correction`` is the network's action in [-1, 1]. Once the base planner's own episode
is over (B-CPP has reached its last waypoint) its action is the lift-out, so a zero correction
reproduces the planner exactly: the same sand, the same Height Diff, Changed and Execution.
Training (:mod:`sandshape.rl.residual`) starts from a zero correction for that reason.
Nothing here imports torch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes.strategy import EpisodeBatch, Strategy, lift_actions
from sandshape.errors import ConfigError

#: Largest correction scale: beyond 2 a correction can reverse any base action and more.
MAX_SCALE = 2.0


@dataclass(frozen=True)
class ResidualSpec:
    """What a residual policy adds its correction to.

    Parameters
    ----------
    base : str
        The base planner as a method spec, e.g. ``"bcpp:tool_depth=lowest"``. It must plan
        its whole episode up front (``Strategy.plans_ahead``), so that its actions depend on
        the goal, the start and the observation alone, never on the simulator's state.
    scale : float
        The correction's weight: the network's action in [-1, 1] times ``scale`` is added to
        the base action (then clipped to [-1, 1]).
    """

    base: str = "bcpp:tool_depth=lowest"
    scale: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.base, str) or not self.base.strip():
            raise ConfigError(f"residual base must name a planner, got {self.base!r}")
        scale = self.scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float)):
            raise ConfigError(f"residual scale must be a number, got {scale!r}")
        if not 0.0 < scale <= MAX_SCALE:
            raise ConfigError(f"residual scale must lie in (0, {MAX_SCALE:g}], got {scale!r}")
        make_base(self.base)  # an unknown planner, option or one that does not plan ahead

    def to_dict(self) -> dict[str, Any]:
        return {"base": self.base, "scale": float(self.scale)}


def make_base(spec: str) -> Strategy:
    """The base planner of method ``spec``; ConfigError unless it plans ahead."""
    from sandshape.episodes.methods import make_strategy

    strategy = make_strategy(spec)
    if not strategy.plans_ahead:
        raise ConfigError(
            f"residual base {spec!r} does not plan its episode ahead; a residual needs a "
            "planner whose actions follow from the goal and start alone, such as bcpp"
        )
    return strategy


def compose(base: np.ndarray, correction: np.ndarray, scale: float) -> np.ndarray:
    """``clip(base + scale * correction, -1, 1)``: the action a residual policy executes,
    ``(B, 3)`` from the base planner's ``(B, 3)`` and the network's ``(B, 3)``."""
    return np.clip(np.asarray(base) + scale * np.asarray(correction), -1.0, 1.0)


LATE_STEPS = 2
"""Steps behind B-CPP's own schedule after which the base planner gives a waypoint up and
heads for the next one (see :class:`BaseActions`)."""


def _due_steps(waypoints: np.ndarray, start: np.ndarray, max_delta: float) -> np.ndarray:
    """``(K,)`` the step at which an unperturbed follower reaches each waypoint ``(K, 3)``."""
    path = np.vstack([start[None], waypoints])
    return np.cumsum(np.ceil(np.abs(np.diff(path, axis=0)).max(axis=1) / max_delta - 1e-9))


class BaseActions:
    """A base planner driving B episodes for a residual policy: its actions, then lift-out.

    The planner's follower heads for each waypoint until the tool is within 0.1 mm of it
    (:class:`~sandshape.planners.follower.WaypointFollower`); under a correction that pushes
    the other way it would never get there and stall at its first waypoint, above the sand,
    for the rest of the episode. So the follower also keeps the planner's own schedule: a
    waypoint the unperturbed tool would have reached :data:`LATE_STEPS` steps ago is given up
    and the next one is the target. Without a correction the tool is never late, and the
    actions are the planner's, to the bit.

    Parameters
    ----------
    spec : ResidualSpec
        The base planner.
    """

    def __init__(self, spec: ResidualSpec) -> None:
        self.spec = spec
        self.planner = make_base(spec.base)
        self._env: EnvConfig | None = None
        self._done = np.zeros(0, dtype=bool)
        self._t = 0

    def reset(self, batch: EpisodeBatch, obs: dict[str, np.ndarray]) -> None:
        """Plan the B episodes of ``batch`` (the planner's own ``reset`` sets its horizon)."""
        from sandshape.planners.follower import WaypointFollower

        self.planner.reset(batch, obs)
        env = batch.config
        plans = getattr(self.planner, "plans", None)  # B-CPP keeps the plans its reset made
        if plans is None or len(plans) != batch.size:
            plans = [
                self.planner.plan(batch.goals[b], batch.goal_masks[b], batch.ee_start[b], env.sand)
                for b in range(batch.size)
            ]
        self.follower = WaypointFollower([p.waypoints for p in plans], env)
        # each episode's due step per waypoint, padded with "never" past its last
        self._due = np.full(self.follower.waypoints.shape[:2], np.inf)
        for b, plan in enumerate(plans):
            self._due[b, : len(plan.waypoints)] = _due_steps(
                plan.waypoints, plan.start, env.max_delta
            )
        self._env = env
        self._done = np.zeros(batch.size, dtype=bool)
        self._t = 0

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """``(B, 3)`` the planner's actions on its schedule; the lift-out for episodes it has
        finished (every waypoint reached or given up, or past its horizon), as a rollout's
        idle tool does once a planner is done."""
        assert self._env is not None, "reset() first"
        follower = self.follower
        given_up = (self._due + LATE_STEPS <= self._t).sum(axis=1)
        follower.next = np.maximum(follower.next, np.minimum(given_up, follower.counts))
        actions = follower.act(obs)
        self._done |= follower.done | (self._t >= self.planner.horizon)
        self._t += 1
        return np.where(self._done[:, None], lift_actions(obs["ee_pos"], self._env), actions)
