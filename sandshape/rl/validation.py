"""Validation during training: paired episodes on held-out training goals, drawn, run and
measured as the evaluation harness does."""

from __future__ import annotations

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes.draw import paired_episodes
from sandshape.episodes.metrics import PAPER_METRICS, episode_metrics
from sandshape.episodes.run import rollout
from sandshape.episodes.strategy import Strategy
from sandshape.goals import GoalSet

RETURN_KEY = "episode_return"
"""Key of the mean episode return in a validation's metrics."""


def validate(
    strategy: Strategy,
    goals: GoalSet,
    env_config: EnvConfig,
    episodes: int,
    seed: int,
    batch_size: int = 50,
    method: str = "rl",
) -> dict[str, float]:
    """Means of the paper's metrics (:data:`~sandshape.episodes.metrics.PAPER_METRICS`) and of
    the episode return (``episode_return``: the environment's unscaled reward summed over each
    episode's steps) over paired episodes.

    Episode ``k`` is drawn by :func:`~sandshape.episodes.draw.paired_episodes` from
    ``(seed, k)``, as the evaluation harness draws it for method label ``method``: the same
    goal, placement, start, sensor generator and method generator.
    """
    names = (*PAPER_METRICS, RETURN_KEY)
    values: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for start in range(0, episodes, batch_size):
        index = np.arange(start, min(start + batch_size, episodes))
        drawn = paired_episodes(method, goals, index, seed, env_config)
        rewards: list[np.ndarray] = []

        def keep_reward(step, rewards=rewards) -> None:
            rewards.append(step.reward)

        ran = rollout(strategy, drawn.batch, drawn.sensor_rngs, on_step=keep_reward)
        result = episode_metrics(drawn.batch, ran)
        for name in PAPER_METRICS:
            values[name].append(result[name])
        # (B, T) rewards, summed up to each episode's own length
        per_step = np.stack(rewards, axis=1) if rewards else np.zeros((index.size, 0))
        counted = np.arange(per_step.shape[1])[None, :] < ran.horizon[:, None]
        values[RETURN_KEY].append(np.where(counted, per_step, 0.0).sum(axis=1))
    return {name: float(np.concatenate(values[name]).mean()) for name in names}
