"""RAND: start at the sand surface over a random goal cell, then uniform random actions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.episodes.strategy import EpisodeBatch, Strategy
from sandshape.errors import ConfigError


@dataclass(frozen=True)
class RandConfig:
    """RAND settings.

    Parameters
    ----------
    steps : int, optional
        Episode length [steps]; default the environment's horizon (40).
    """

    steps: int | None = None

    def __post_init__(self) -> None:
        if self.steps is not None and (int(self.steps) != self.steps or self.steps < 1):
            raise ConfigError(f"steps must be a positive integer, got {self.steps}")


class RandomStrategy(Strategy):
    """The paper's random baseline.

    Parameters
    ----------
    config : RandConfig, optional
        Episode length.
    """

    name = "rand"
    config_class = RandConfig

    def __init__(self, config: RandConfig | None = None) -> None:
        super().__init__()
        self.config = config or RandConfig()
        self._actions = np.zeros((0, 0, 3))
        self._t = 0

    def start_positions(self, batch: EpisodeBatch) -> np.ndarray:
        c, h0 = batch.config.sand.cell_size, batch.config.sand.h0
        starts = np.empty((batch.size, 3))
        for b, rng in enumerate(batch.rngs):
            rows, cols = np.nonzero(batch.goal_masks[b])
            if rows.size == 0:
                starts[b] = batch.ee_start[b]
                continue
            k = rng.integers(rows.size)
            starts[b] = (cols[k] + 0.5) * c, (rows[k] + 0.5) * c, h0
        return starts

    def reset(self, batch: EpisodeBatch, obs: dict[str, np.ndarray]) -> None:
        steps = self.config.steps or batch.config.max_steps
        # Drawn up front, one stream per episode, so batching never changes an episode.
        self._actions = np.stack([rng.uniform(-1.0, 1.0, size=(steps, 3)) for rng in batch.rngs])
        self._t = 0
        self.horizon = np.full(batch.size, steps, dtype=np.int64)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        t = min(self._t, self._actions.shape[1] - 1)
        self._t += 1
        return self._actions[:, t]
