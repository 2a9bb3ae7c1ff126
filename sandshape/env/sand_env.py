"""The Gymnasium environment: one sand box, one goal, a kinematic end-effector (SPEC section 5)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import HeightSource, ShapingCore
from sandshape.env.episodes import EpisodeSpec, check_placeable, placed_goal, sample_episode
from sandshape.env.observations import action_space, observation_space
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet, default_goal_set_path


def load_default_goals(split: str) -> GoalSet:
    """The shipped goal set of ``split`` ("train" or "test")."""
    return GoalSet.load(default_goal_set_path(split))


def split_info(info: dict[str, np.ndarray], index: int) -> dict[str, Any]:
    """The info entries of batch item ``index`` as Python scalars."""
    return {key: value[index].item() for key, value in info.items()}


class SandShapingEnv(gym.Env):
    """Press a goal imprint into a sand bed.

    Parameters
    ----------
    config : EnvConfig, optional
        Episode, action and reward settings.
    goals : GoalSet, optional
        Goals to draw episodes from; default the shipped set of ``split``.
    split : str
        "train" or "test" when ``goals`` is not given.
    height_source : callable, optional
        Observed heights from the simulator (default: privileged).
    render_mode : str, optional
        ``"rgb_array"``: :meth:`render` returns the height map (blue deeper, red higher than
        the flat bed), the goal area's border darkened and the tool footprint white.

    Notes
    -----
    ``reset(options={"episode": EpisodeSpec})`` starts a given episode instead of a random one.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: EnvConfig | None = None,
        goals: GoalSet | None = None,
        split: str = "train",
        height_source: HeightSource | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.config = config or EnvConfig()
        self.goals = goals if goals is not None else load_default_goals(split)
        check_placeable(self.goals, self.config)
        self.core = ShapingCore(self.config, 1, height_source)
        self.observation_space = observation_space(self.config)
        self.action_space = action_space()
        self.episode: EpisodeSpec | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        super().reset(seed=seed)
        spec = (options or {}).get("episode")
        if spec is None:
            spec = sample_episode(self.np_random, len(self.goals), self.config)
        self.episode = spec
        goal = placed_goal(self.goals, spec, self.config)
        obs = self.core.reset(goal[None], spec.ee_start[None])
        return _unbatch(obs), {"goal_index": spec.goal_index, "shift": spec.shift}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        obs, reward, truncated, info = self.core.step(np.asarray(action)[None])
        return _unbatch(obs), float(reward[0]), False, bool(truncated[0]), split_info(info, 0)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from sandshape.viz import height_map_rgb

        return height_map_rgb(
            self.core.sim.heights[0],
            self.config.sand.h0,
            self.core.sim.tool_mask()[0],
            self.core.goal_mask[0],
        )


def _unbatch(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {key: value[0] for key, value in obs.items()}
