"""B episodes of one :class:`ShapingCore`, each with its own random stream, and the
construction both vector envs (Stable-Baselines3's and Gymnasium's) share.

Environment ``i`` seeded with ``s`` draws exactly the episodes of a single
:class:`~sandshape.env.SandShapingEnv` reset with ``seed=s``, so batched transitions equal
those of B single environments.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.embodiment import Embodiment
from sandshape.env.episodes import check_goals, placed_goal, sample_episode
from sandshape.env.height_source import HeightSource
from sandshape.env.observations import action_space, observation_space
from sandshape.env.sand_env import (
    check_render_mode,
    episode_options,
    load_default_goals,
    spawn_rng,
)
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet


class BatchedEpisodes:
    """Starts and restarts the episodes of a batched core.

    Parameters
    ----------
    num_envs, config, goals, split, height_source, embodiment
        As for :class:`BatchedEnv`.
    """

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        goals: GoalSet | None = None,
        split: str = "train",
        height_source: HeightSource | None = None,
        embodiment: Embodiment | None = None,
    ) -> None:
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.config = config or EnvConfig()
        self.goals = goals if goals is not None else load_default_goals(split)
        check_goals(self.goals, self.config)
        self.core = ShapingCore(self.config, int(num_envs), height_source, embodiment)
        self.rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self.episodes: list[Any] = [None] * int(num_envs)

    def seed(self, env: int, seed: int | None) -> None:
        """Reseed environment ``env`` as ``SandShapingEnv.reset(seed=seed)`` would."""
        if seed is not None:
            self.rngs[env] = seeding.np_random(seed)[0]

    def start(
        self, index: np.ndarray, options: Sequence[dict[str, Any] | None] | None = None
    ) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
        """(Re)start environments ``index``; returns the batch observation and their reset
        infos (``goal_index``, ``shift``), aligned with ``index``."""
        index = np.asarray(index, dtype=np.int64)
        options = options if options is not None else [None] * index.size
        specs = []
        for env, env_options in zip(index, options, strict=True):
            spec = episode_options(env_options, len(self.goals), self.config)
            if spec is None:
                spec = sample_episode(self.rngs[env], len(self.goals), self.config)
            specs.append(spec)
        goals = np.stack([placed_goal(self.goals, spec, self.config) for spec in specs])
        starts = np.stack([spec.ee_start for spec in specs])
        rngs = [spawn_rng(self.rngs[env]) for env in index]
        obs = self.core.reset(goals, starts, index, rngs=rngs)
        for env, spec in zip(index, specs, strict=True):
            self.episodes[env] = spec
        return obs, [{"goal_index": s.goal_index, "shift": s.shift} for s in specs]

    def image(self, env: int) -> np.ndarray:
        """The ``rgb_array`` rendering of environment ``env`` (see ``SandShapingEnv.render``)."""
        from sandshape.viz import height_map_rgb

        sim = self.core.sim
        return height_map_rgb(
            sim.heights[env], self.config.sand.h0, sim.tool_mask()[env], self.core.goal_mask[env]
        )


class BatchedEnv:
    """Base of the vector envs: B environments over one :class:`BatchedEpisodes`.

    Checks ``render_mode``, builds ``self.batch`` and sets ``config``, ``goals`` and
    ``render_mode``, then hands the single-environment spaces to :meth:`_init_spaces`, which
    each vector API lays out in its own way. List it before the vector API's class, so that
    this constructor is the one called.

    Parameters
    ----------
    num_envs : int
        Number of environments B.
    config, goals, split, height_source, embodiment, render_mode : optional
        As for :class:`~sandshape.env.SandShapingEnv`.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: EnvConfig | None = None,
        goals: GoalSet | None = None,
        split: str = "train",
        height_source: HeightSource | None = None,
        embodiment: Embodiment | None = None,
        render_mode: str | None = None,
    ) -> None:
        check_render_mode(render_mode)
        self.batch = BatchedEpisodes(num_envs, config, goals, split, height_source, embodiment)
        self.config, self.goals = self.batch.config, self.batch.goals
        self.render_mode = render_mode
        self._init_spaces(int(num_envs), observation_space(self.config), action_space())

    def _init_spaces(self, num_envs: int, single_observation_space, single_action_space) -> None:
        """Set up the vector API's spaces (and whatever else it needs) for B = ``num_envs``."""
        raise NotImplementedError

    def _images(self) -> list[np.ndarray] | None:
        """Every environment's ``rgb_array`` rendering; None without a render mode."""
        if self.render_mode != "rgb_array":
            return None
        return [self.batch.image(env) for env in range(len(self.batch.episodes))]
