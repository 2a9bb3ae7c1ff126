"""Validation during training: paired episodes on held-out training goals, the harness's metrics."""

from __future__ import annotations

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.episodes import paired_episode, placed_goal
from sandshape.goals import GoalSet, goal_mask
from sandshape.planners.base import EpisodeBatch, Strategy

METRICS = ("height_diff_mm", "changed_pct", "execution_steps")


def split_goals(goals: GoalSet, fraction: float, seed: int) -> tuple[GoalSet, GoalSet]:
    """``(train, validation)`` parts of a goal set, a seeded random ``fraction`` held out."""
    order = np.random.default_rng([seed, 0x5A11D]).permutation(len(goals))
    n_val = max(1, round(fraction * len(goals)))
    return _subset(goals, np.sort(order[n_val:])), _subset(goals, np.sort(order[:n_val]))


def _subset(goals: GoalSet, index: np.ndarray) -> GoalSet:
    return GoalSet(
        goals.heights[index],
        goals.families[index],
        goals.seeds[index],
        [goals.params[i] for i in index],
        goals.cell_size,
        goals.h0,
    )


def validate(
    strategy: Strategy,
    goals: GoalSet,
    env_config: EnvConfig,
    episodes: int,
    seed: int,
    batch_size: int = 50,
) -> dict[str, float]:
    """Mean Height Diff [mm], Changed [%] and Execution [steps] over paired episodes.

    Episode ``k`` is drawn from ``(seed, k)`` exactly as the evaluation harness draws it.
    """
    from sandshape.evaluate.harness import episode_metrics, rollout

    values: dict[str, list[np.ndarray]] = {name: [] for name in METRICS}
    for start in range(0, episodes, batch_size):
        index = range(start, min(start + batch_size, episodes))
        specs = [paired_episode(seed, k, len(goals), env_config) for k in index]
        placed = np.stack([placed_goal(goals, spec, env_config) for spec in specs])
        rngs = tuple(np.random.default_rng([seed, k, 0x7A1]) for k in index)
        batch = EpisodeBatch(
            placed,
            goal_mask(placed, env_config.sand.h0),
            np.stack([s.ee_start for s in specs]),
            env_config,
            rngs,
        )
        result = episode_metrics(batch, rollout(strategy, batch))
        for name in METRICS:
            values[name].append(result[name])
    return {name: float(np.concatenate(values[name]).mean()) for name in METRICS}
