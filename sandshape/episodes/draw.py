"""Drawing batches of episodes: goals placed, starts, the method's and the sensor's generators.

Paired episodes (evaluation, validation during training) derive everything from
``(seed, episode)``: episode ``k`` has the same goal, placement, start and sensor noise for
every method, and each method gets its own generator keyed by its label. Training episodes
(demonstrations) draw from one running generator instead.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.episodes import EpisodeSpec, paired_episode, placed_goal, sample_episode
from sandshape.episodes.methods import MethodSpec
from sandshape.episodes.strategy import EpisodeBatch
from sandshape.goals import GoalSet, goal_mask

#: Key of the height source's random stream: the same for every method, so a noisy sensor is
#: paired across methods like the goal, placement and start.
HEIGHT_SOURCE_KEY = zlib.crc32(b"height_source")


def method_rng_key(method: str) -> int:
    """A stable integer for a method label (Python's ``hash`` is salted per process)."""
    return zlib.crc32(method.encode())


def sensor_rngs(seed: int, episodes: np.ndarray) -> list[np.random.Generator]:
    """The height source's generators of paired episodes ``episodes``: the same for every method."""
    return [np.random.default_rng([seed, int(k), HEIGHT_SOURCE_KEY]) for k in episodes]


def make_batch(
    placed: np.ndarray,
    starts: np.ndarray,
    env_config: EnvConfig,
    rngs: Sequence[np.random.Generator],
) -> EpisodeBatch:
    """An :class:`EpisodeBatch` of placed goals ``(B, H, W)`` [m] and starts ``(B, 3)`` [m]."""
    placed = np.asarray(placed, dtype=np.float64)
    return EpisodeBatch(
        placed,
        goal_mask(placed, env_config.sand.h0),
        np.asarray(starts, dtype=np.float64),
        env_config,
        tuple(rngs),
    )


@dataclass(frozen=True)
class PairedEpisodes:
    """Paired episodes as one method gets them.

    Attributes
    ----------
    episodes : numpy.ndarray
        ``(B,)`` episode indices.
    specs : tuple of EpisodeSpec
        Each episode's goal index, shift and start.
    batch : EpisodeBatch
        Placed goals, masks, starts and the method's own generators.
    sensor_rngs : list of numpy.random.Generator
        The height source's generators (the same for every method).
    """

    episodes: np.ndarray
    specs: tuple[EpisodeSpec, ...]
    batch: EpisodeBatch
    sensor_rngs: list[np.random.Generator]

    @property
    def goal_index(self) -> np.ndarray:
        """``(B,)`` index of each episode's goal in the goal set."""
        return np.array([s.goal_index for s in self.specs], dtype=np.int64)


def paired_episodes(
    method: MethodSpec | str,
    goals: GoalSet,
    episodes: np.ndarray,
    seed: int,
    env_config: EnvConfig,
) -> PairedEpisodes:
    """The paired episodes ``episodes`` of a run with ``seed``, as ``method`` gets them."""
    spec = method if isinstance(method, MethodSpec) else MethodSpec.parse(method)
    episodes = np.asarray(episodes, dtype=np.int64)
    specs = tuple(paired_episode(seed, int(k), len(goals), env_config) for k in episodes)
    placed = np.stack([placed_goal(goals, s, env_config) for s in specs])
    key = method_rng_key(spec.label)
    rngs = [np.random.default_rng([seed, int(k), key]) for k in episodes]
    batch = make_batch(placed, np.stack([s.ee_start for s in specs]), env_config, rngs)
    return PairedEpisodes(episodes, specs, batch, sensor_rngs(seed, episodes))


def episode_batch(
    method: MethodSpec | str,
    goals: GoalSet,
    episodes: np.ndarray,
    seed: int,
    env_config: EnvConfig,
) -> EpisodeBatch:
    """The :class:`EpisodeBatch` of :func:`paired_episodes`."""
    return paired_episodes(method, goals, episodes, seed, env_config).batch


def sampled_batch(
    rng: np.random.Generator, goals: GoalSet, size: int, env_config: EnvConfig
) -> EpisodeBatch:
    """``size`` training episodes drawn from ``rng`` as the vector envs draw them (goal, shift,
    start), then one generator per episode for the strategy, in this order."""
    specs = [sample_episode(rng, len(goals), env_config) for _ in range(size)]
    placed = np.stack([placed_goal(goals, spec, env_config) for spec in specs])
    starts = np.stack([spec.ee_start for spec in specs])
    rngs = [np.random.default_rng(rng.integers(2**63)) for _ in range(size)]
    return make_batch(placed, starts, env_config, rngs)
