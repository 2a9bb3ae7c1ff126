"""The Gymnasium environment: one sand box, one goal, one end-effector."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.embodiment import Embodiment
from sandshape.env.episodes import (
    EpisodeSpec,
    check_episode,
    check_goals,
    placed_goal,
    sample_episode,
)
from sandshape.env.height_source import HeightSource
from sandshape.env.observations import action_space, observation_space
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet
from sandshape.goals.shipped import load_shipped_goals

RESET_OPTIONS = ("episode",)


def load_default_goals(split: str) -> GoalSet:
    """The shipped goal set of ``split`` ("train" or "test")."""
    return load_shipped_goals(split)


def split_info(info: dict[str, np.ndarray], index: int) -> dict[str, Any]:
    """The info entries of batch item ``index`` as Python scalars."""
    return {key: value[index].item() for key, value in info.items()}


def episode_options(options: dict[str, Any] | None, n_goals: int, config: EnvConfig):
    """The ``EpisodeSpec`` of reset ``options`` (None: draw one), validated."""
    options = dict(options or {})
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ConfigError(f"unknown reset options {unknown}; known: {', '.join(RESET_OPTIONS)}")
    spec = options.get("episode")
    if spec is not None:
        check_episode(spec, n_goals, config)
    return spec


def check_render_mode(render_mode: str | None) -> None:
    """ConfigError unless ``render_mode`` is None or ``"rgb_array"`` (the only mode)."""
    if render_mode not in (None, "rgb_array"):
        raise ConfigError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")


def spawn_rng(rng: np.random.Generator) -> np.random.Generator:
    """A child generator of ``rng`` for the height source; ``rng``'s own stream is untouched."""
    return rng.spawn(1)[0]


class SandShapingEnv(gym.Env):
    """Press a goal imprint into a sand bed with a cubic end-effector.

    A 32 x 32 cm box of sand 6 cm deep (1 cm cells) holds a goal: a shallow imprint (a
    rectangle, an L, a terraced polygon or the negative of a fresco fragment) placed with a
    random shift. The agent moves a 2 x 2 cm tool in small steps; wherever the tool's bottom is
    below the surface it pushes sand aside, and the sand settles to its 30 degree angle of
    repose.

    ==================  ========================================================================
    Action space        ``Box(-1, 1, (3,), float32)``: end-effector increment ``(dx, dy, dz)``
                        in units of ``max_delta`` (4 cm) per axis; clipped to [-1, 1], the
                        position then clipped to the workspace (box in x, y; 0-16 cm in z)
    Observation space   ``Dict`` of float32 arrays in [-1, 1]: ``ee_pos``, ``ee_pos_prev``
                        ``(3,)`` (positions normalised over the workspace), ``height_diff``
                        ``(1, H, W)`` (goal - observed heights over 25 mm), ``ee_mask`` and
                        ``goal_mask`` ``(1, H, W)`` (0 or 1)
    Import              ``gymnasium.make("sandshape/SandShaping-v0")`` after ``import sandshape``
    ==================  ========================================================================

    **Rewards.** Shaping plus movement, both in ``info``: ``reward_shaping`` is
    ``alpha_c * (d_{t-1} - d_t)`` (delta) or the progressive variant (new best distance
    rewarded, new damage outside the goal area penalised), where ``d`` is the mean absolute
    height error [mm]; ``reward_movement`` rewards being close to and over the goal area
    (``RewardConfig(movement=False)`` drops it).

    **Starting state.** Flat sand at ``h0``; a goal drawn from the goal set with a shift of up
    to +-3 cells; the tool at a uniform random point of the 30 x 30 x 5 cm cuboid 2 cm above
    the sand.

    **Episode end.** There is no terminal state; the episode is truncated after ``max_steps``
    (40) steps.

    **Info.** ``reward_shaping``, ``reward_movement``, ``d_hat_mm``, ``d_hat_outside_mm``,
    ``distance_to_goal_m``, ``in_sand``, ``immersed`` and the embodiment's extras; ``reset``
    returns ``goal_index`` and ``shift``.

    Parameters
    ----------
    config : EnvConfig, optional
        Box, horizon, action scale, rewards, ``height_source`` and ``robot`` names.
    goals : GoalSet, optional
        Goals to draw episodes from; default the shipped set of ``split``. Their grid, cell
        size and ``h0`` must match ``config.sand`` (see ``sandshape.goals.sand_config_for``).
    split : str
        "train" or "test" when ``goals`` is not given.
    height_source : HeightSource, optional
        What the agent observes; default built from ``config.height_source``.
    embodiment : Embodiment, optional
        What moves the tool; default built from ``config.robot``.
    render_mode : str, optional
        ``"rgb_array"``: :meth:`render` returns the height map (blue deeper, red higher than
        the flat bed), the goal area's border darkened and the tool footprint white.

    Notes
    -----
    ``reset(options={"episode": EpisodeSpec(...)})`` starts a given episode instead of a
    random one. The height source is reset with a child generator of ``np_random``.

    Version history: v0, the first release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        config: EnvConfig | None = None,
        goals: GoalSet | None = None,
        split: str = "train",
        height_source: HeightSource | None = None,
        embodiment: Embodiment | None = None,
        render_mode: str | None = None,
    ) -> None:
        check_render_mode(render_mode)
        self.render_mode = render_mode
        self.config = config or EnvConfig()
        self.goals = goals if goals is not None else load_default_goals(split)
        check_goals(self.goals, self.config)
        self.core = ShapingCore(self.config, 1, height_source, embodiment)
        self.observation_space = observation_space(self.config)
        self.action_space = action_space()
        self.episode: EpisodeSpec | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict, dict]:
        super().reset(seed=seed)
        spec = episode_options(options, len(self.goals), self.config)
        if spec is None:
            spec = sample_episode(self.np_random, len(self.goals), self.config)
        goal = placed_goal(self.goals, spec, self.config)
        obs = self.core.reset(goal[None], spec.ee_start[None], rngs=[spawn_rng(self.np_random)])
        self.episode = spec
        return _unbatch(obs), {"goal_index": spec.goal_index, "shift": spec.shift}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        """Move the tool by one increment, let the sand settle, observe and score.

        Parameters
        ----------
        action : numpy.ndarray
            ``(3,)`` end-effector increment ``(dx, dy, dz)`` in units of ``max_delta`` (4 cm).

        Returns
        -------
        observation : dict
            The observation dict (see the class docstring), float32 in [-1, 1].
        reward : float
            Shaping plus movement reward.
        terminated : bool
            Always False (there is no terminal state).
        truncated : bool
            True at the ``max_steps``-th step.
        info : dict
            The reward terms and the step's diagnostics as Python scalars.
        """
        # a list, not np.asarray: a ragged or complex action is then one ConfigError
        obs, reward, truncated, info = self.core.step([action])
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
