"""What one episode starts from: a placed goal and an end-effector start, drawn from a seed."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.goals import GoalSet, place_goal, random_shift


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
