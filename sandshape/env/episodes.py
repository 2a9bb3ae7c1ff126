"""What one episode starts from: a placed goal and an end-effector start, drawn from a seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet, check_goals_fit, goal_mask, place_goal, random_shift
from sandshape.goals.rules import window_bounds


@dataclass(frozen=True)
class EpisodeSpec:
    """The random choices that fix one episode.

    Attributes
    ----------
    goal_index : int
        Index into the goal set.
    shift : tuple of int
        ``(dy, dx)`` placement shift of the goal [cells].
    ee_start : numpy.ndarray
        ``(3,)`` start of the end-effector bottom-centre, box frame [m].
    """

    goal_index: int
    shift: tuple[int, int]
    ee_start: np.ndarray


def sample_start(rng: np.random.Generator, config: EnvConfig) -> np.ndarray:
    """Draw an end-effector start uniformly in the start cuboid over the box centre [m]."""
    box_x, box_y = config.sand.box_size
    size = np.asarray(config.start_size)
    low = np.array(
        [(box_x - size[0]) / 2, (box_y - size[1]) / 2, config.sand.h0 + config.start_clearance]
    )
    return low + rng.uniform(0.0, 1.0, size=3) * size


def sample_episode(rng: np.random.Generator, n_goals: int, config: EnvConfig) -> EpisodeSpec:
    """Draw goal, placement and start of one episode, always in this order from ``rng``."""
    goal_index = int(rng.integers(n_goals))
    shift = random_shift(rng, config.max_shift)
    return EpisodeSpec(goal_index, shift, sample_start(rng, config))


def paired_episode(seed: int, index: int, n_goals: int, config: EnvConfig) -> EpisodeSpec:
    """Episode ``index`` of an evaluation with ``seed``: the same for every method."""
    return sample_episode(np.random.default_rng([seed, index]), n_goals, config)


def placed_goal(goals: GoalSet, spec: EpisodeSpec, config: EnvConfig) -> np.ndarray:
    """The goal of ``spec`` shifted into place, ``(H, W)`` heights [m]."""
    return place_goal(
        goals.heights[spec.goal_index], spec.shift, config.sand.h0, window=config.goal_window
    )


def check_episode(spec: object, n_goals: int, config: EnvConfig) -> None:
    """Raise ConfigError unless ``spec`` is an :class:`EpisodeSpec` this env can start."""
    if not isinstance(spec, EpisodeSpec):
        raise ConfigError(
            f"reset option 'episode' must be an EpisodeSpec, got {type(spec).__name__}"
        )
    index = spec.goal_index
    if not isinstance(index, int | np.integer) or not 0 <= index < n_goals:
        raise ConfigError(f"episode goal_index must be an integer in [0, {n_goals}), got {index!r}")
    shift = np.asarray(spec.shift)
    if (
        shift.shape != (2,)
        or not np.issubdtype(shift.dtype, np.integer)
        or np.abs(shift).max() > config.max_shift
    ):
        raise ConfigError(
            f"episode shift must be two integers within +-{config.max_shift}, got {spec.shift!r}"
        )
    start = np.asarray(spec.ee_start)
    if (
        start.shape != (3,)
        or not np.issubdtype(start.dtype, np.number)
        or not np.isfinite(start).all()
    ):
        raise ConfigError(f"episode ee_start must be 3 finite numbers [m], got {spec.ee_start!r}")


def check_goals(goals: GoalSet, config: EnvConfig) -> None:
    """Raise ConfigError unless ``goals`` match ``config.sand`` and are placeable."""
    check_goals_fit(goals, config.sand)
    check_placeable(goals, config)


def check_placeable(goals: GoalSet, config: EnvConfig) -> None:
    """Raise ConfigError unless every goal fits the central window under every shift.

    Checked once up front, so that a bad goal fails before any episode runs, with its index.
    """
    masks = goal_mask(goals.heights, config.sand.h0)
    rows, cols = config.sand.grid_shape
    r0, r1, c0, c1 = window_bounds(rows, cols, config.goal_window, config.max_shift)
    inner = np.zeros((rows, cols), dtype=bool)
    inner[r0:r1, c0:c1] = True
    outside = (masks & ~inner).any(axis=(1, 2))
    if outside.any():
        index = int(np.flatnonzero(outside)[0])
        rows_used = np.flatnonzero(masks[index].any(axis=1))
        cols_used = np.flatnonzero(masks[index].any(axis=0))
        raise ConfigError(
            f"goal {index} (rows {rows_used[0]}-{rows_used[-1]}, cols {cols_used[0]}-"
            f"{cols_used[-1]}) does not stay inside the central {config.goal_window} x "
            f"{config.goal_window} cells under a +-{config.max_shift}-cell shift; "
            f"{int(outside.sum())} of {len(goals)} goals are too large or off-centre"
        )
