"""The one rollout: a strategy drives a batch of episodes in a :class:`ShapingCore`.

Evaluation, validation during training, ``plan --simulate``, model-mismatch runs and
planner demonstrations all run episodes through :func:`rollout`; demonstrations read every
transition through its ``on_step`` hook.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from sandshape.env.core import ShapingCore
from sandshape.env.height_source import HeightSource
from sandshape.episodes.strategy import EpisodeBatch, Strategy
from sandshape.sim.config import SandConfig


@dataclass
class Rollout:
    """How B episodes of one strategy ended."""

    final: np.ndarray
    """``(B, H, W)`` heights at each episode's last step [m]."""
    in_sand: np.ndarray
    """``(B, T)`` bool, tool immersed in the sand after each step."""
    horizon: np.ndarray
    """``(B,)`` episode lengths [steps]."""
    tool: np.ndarray
    """``(B, T + 1, 3)`` tool positions at the start and after each step [m]; past an
    episode's length, where its idle tool rests."""
    tracking_error: np.ndarray
    """``(B,)`` mean over each episode's steps of the embodiment's ``tracking_error_m`` [m];
    0 where it reports none (the kinematic tool)."""
    start: np.ndarray
    """``(B, H, W)`` heights at the start [m]."""


@dataclass(frozen=True)
class Step:
    """One transition of a batch, as the ``on_step`` hook of :func:`rollout` receives it."""

    t: int
    """Step index (0-based)."""
    obs: dict[str, np.ndarray]
    """Observation before the step."""
    actions: np.ndarray
    """``(B, 3)`` the strategy's actions (after the idle action past its horizon)."""
    executed: np.ndarray
    """``(B, 3)`` the actions applied (``actions`` through ``explore``, if given)."""
    next_obs: dict[str, np.ndarray]
    """Observation after the step."""
    reward: np.ndarray
    """``(B,)`` the environment's rewards."""
    info: dict[str, np.ndarray]
    """The core's per-step information (``immersed``, ...)."""


def rollout(
    strategy: Strategy,
    batch: EpisodeBatch,
    sensor_rngs: Sequence[np.random.Generator] | None = None,
    height_source: HeightSource | None = None,
    sand: SandConfig | None = None,
    start_heights: np.ndarray | None = None,
    *,
    length: int | None = None,
    idle_action: np.ndarray | None = None,
    explore: Callable[[int, np.ndarray], np.ndarray] | None = None,
    on_step: Callable[[Step], None] | None = None,
) -> Rollout:
    """Run a strategy on a batch of episodes: start, reset, act until each horizon, or until
    the strategy reports the episode :meth:`~sandshape.episodes.strategy.Strategy.finished`.

    Parameters
    ----------
    strategy : Strategy
        The method.
    batch : EpisodeBatch
        Goals, starts, settings and the method's own generators.
    sensor_rngs : sequence of numpy.random.Generator, optional
        One per episode for the height source (see
        :func:`~sandshape.episodes.draw.sensor_rngs`); default fixed ones.
    height_source : HeightSource, optional
        Default built from ``batch.config.height_source``.
    sand : SandConfig, optional
        The true sand model, replacing ``batch.config.sand`` (model mismatch); the strategy
        still sees ``batch.config``.
    start_heights : numpy.ndarray, optional
        ``(B, H, W)`` start bed [m] replacing the flat one (model mismatch).
    length : int, optional
        Run every episode for exactly this many steps, ignoring ``finished``: past the
        strategy's horizon the tool does ``idle_action`` (demonstrations show an episode's end).
        Default: each episode ends at its horizon or when finished.
    idle_action : numpy.ndarray, optional
        ``(3,)`` action past an episode's horizon; default standing still (zeros).
    explore : callable, optional
        ``explore(t, actions) -> executed``: the actions applied instead of the strategy's own
        (exploration noise); default the strategy's own.
    on_step : callable, optional
        Called with a :class:`Step` after every step.
    """
    batch = batch.with_start(strategy.start_positions(batch))
    env_config = replace(batch.config, max_steps=np.iinfo(np.int32).max)
    if sand is not None:
        env_config = replace(env_config, sand=sand)
    core = ShapingCore(env_config, batch.size, height_source)
    obs = core.reset(batch.goals, batch.ee_start, rngs=sensor_rngs)
    if start_heights is not None:
        # the tool starts above the sand, so the bed can be swapped under it
        core.sim.set_state(replace(core.sim.get_state(), heights=start_heights))
        obs = core.observe()
    start = core.sim.heights.copy()
    # a read-only handle on the true sand: copies only, a strategy cannot change it
    strategy.bind_sim(core.sim.get_state)
    strategy.bind_observed(core.observed)
    strategy.reset(batch, obs)
    planned = np.array(strategy.horizon, dtype=np.int64)
    horizon = planned.copy() if length is None else np.full(batch.size, length, dtype=np.int64)
    idle = np.zeros(3) if idle_action is None else np.asarray(idle_action, dtype=np.float64)
    longest = int(horizon.max(initial=0))
    in_sand = np.zeros((batch.size, longest), dtype=bool)
    tool = np.empty((batch.size, longest + 1, 3))
    tool[:, 0] = core.ee_pos
    tracking = np.zeros(batch.size)
    final = core.sim.heights.copy()
    for t in range(longest):
        actions = strategy.act(obs)
        if length is None:
            done = np.asarray(strategy.finished(), dtype=bool) & (horizon > t)
            horizon[done] = t  # completed before this step: its heights now are its final ones
            final[done] = core.sim.heights[done]
            if (horizon <= t).all():
                break
            actions[t >= horizon] = idle
        else:
            actions[t >= planned] = idle
        executed = actions if explore is None else explore(t, actions)
        next_obs, reward, _, info = core.step(executed)
        if on_step is not None:
            on_step(Step(t, obs, actions, executed, next_obs, reward, info))
        obs = next_obs
        in_sand[:, t] = info["immersed"]
        tool[:, t + 1] = core.ee_pos
        tracking += np.where(t < horizon, info.get("tracking_error_m", 0.0), 0.0)
        ending = horizon == t + 1
        final[ending] = core.sim.heights[ending]
    last = int(horizon.max(initial=0))
    tracking /= np.maximum(horizon, 1)
    return Rollout(final, in_sand[:, :last], horizon, tool[:, : last + 1], tracking, start)
