import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from sandshape.env import (
    ENV_ID,
    EnvConfig,
    EpisodeSpec,
    RewardConfig,
    SandShapingEnv,
    SandShapingVecEnv,
    ShapingReward,
)
from sandshape.env.observations import OBSERVATION_KEYS, denormalise_position
from sandshape.errors import ConfigError
from sandshape.evaluate import evaluate
from sandshape.goals import MAX_SHIFT, PLACEMENT_WINDOW, GoalSet, sand_config_for
from sandshape.sim.config import SandConfig


def test_gymnasium_env_checker(small_goals):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(SandShapingEnv(goals=small_goals), skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def test_sb3_env_checker(small_goals):
    """SB3 warns only that the maps are not uint8 images for its default CnnPolicy: they are
    float32 in [-1, 1] on a 32 x 32 grid by design (a custom features extractor reads them)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(SandShapingEnv(goals=small_goals), warn=True)
    messages = {str(w.message) for w in caught}
    expected = [r"minimal resolution for an image is 36x36"]
    for key in ("height_diff", "ee_mask", "goal_mask"):
        expected += [
            rf"observation {key} is an image but its `dtype` is \(float32\)",
            rf"observation space {key} is an image but the upper and lower bounds are not in",
        ]
    assert len(messages) == len(expected)
    for pattern in expected:
        assert any(re.search(pattern, m) for m in messages), pattern


def test_registered_id_makes_the_env(small_goals):
    env = gym.make(ENV_ID, goals=small_goals)
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(OBSERVATION_KEYS)


def test_observations_are_normalised_and_channel_first(small_goals):
    env = SandShapingEnv(goals=small_goals)
    obs, _ = env.reset(seed=3)
    for _ in range(10):
        obs, *_ = env.step(env.action_space.sample())
        for key in ("height_diff", "ee_mask", "goal_mask"):
            assert obs[key].shape == (1, 32, 32) and obs[key].dtype == np.float32
        for value in obs.values():
            assert value.min() >= -1.0 and value.max() <= 1.0
    assert obs["goal_mask"].sum() > 0


def test_horizon_truncates_never_terminates(small_goals):
    env = SandShapingEnv(goals=small_goals)
    env.reset(seed=1)
    for step in range(1, 41):
        _, _, terminated, truncated, _ = env.step(np.zeros(3, dtype=np.float32))
        assert not terminated
        assert truncated == (step == 40)


def test_reset_with_seed_is_deterministic(small_goals):
    env_a, env_b = SandShapingEnv(goals=small_goals), SandShapingEnv(goals=small_goals)
    obs_a, info_a = env_a.reset(seed=11)
    obs_b, info_b = env_b.reset(seed=11)
    assert info_a == info_b
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_b[key])


def test_action_moves_at_most_max_delta_per_axis(small_goals):
    env = SandShapingEnv(goals=small_goals)
    centre = EpisodeSpec(0, (0, 0), np.array([0.16, 0.16, 0.1]))
    obs, _ = env.reset(seed=2, options={"episode": centre})
    before = denormalise_position(obs["ee_pos"], env.config)
    obs, *_ = env.step(np.array([1.0, -1.0, 0.5], dtype=np.float32))
    moved = denormalise_position(obs["ee_pos"], env.config) - before
    np.testing.assert_allclose(moved, [0.04, -0.04, 0.02], atol=1e-6)
    np.testing.assert_allclose(
        denormalise_position(obs["ee_pos_prev"], env.config), before, atol=1e-6
    )


def test_start_lies_in_the_start_cuboid(small_goals):
    env = SandShapingEnv(goals=small_goals)
    for seed in range(20):
        env.reset(seed=seed)
        x, y, z = env.core.ee_pos[0]
        assert 0.01 - 1e-12 <= x <= 0.31 + 1e-12 and 0.01 - 1e-12 <= y <= 0.31 + 1e-12
        assert 0.08 - 1e-12 <= z <= 0.13 + 1e-12


def test_info_reports_every_reward_term(small_goals):
    env = SandShapingEnv(
        goals=small_goals, config=EnvConfig(reward=RewardConfig(shaping=ShapingReward.PROGRESSIVE))
    )
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([0.0, 0.0, -1.0], dtype=np.float32))
    assert reward == pytest.approx(info["reward_shaping"] + info["reward_movement"])
    for key in ("d_hat_mm", "d_hat_outside_mm", "distance_to_goal_m", "in_sand"):
        assert key in info


def test_gymnasium_env_checker_with_rendering(small_goals):
    # made through the registry, so that the checker can try the other render modes too
    env = gym.make(ENV_ID, goals=small_goals, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env)
    assert [str(w.message) for w in caught] == []


def test_render_shows_the_goal_border_and_the_tool(small_goals):
    env = SandShapingEnv(goals=small_goals, render_mode="rgb_array")
    env.reset(seed=0, options={"episode": EpisodeSpec(0, (0, 0), np.array([0.16, 0.16, 0.07]))})
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    assert (frame == 255).all(axis=-1).sum() == 4 * 64  # the 2 x 2 footprint, 8 px per cell
    assert SandShapingEnv(goals=small_goals).render() is None
    with pytest.raises(ValueError, match="render_mode"):
        SandShapingEnv(goals=small_goals, render_mode="human")


def test_goals_that_cannot_be_placed_are_refused_up_front(small_goals):
    from sandshape.errors import ConfigError
    from sandshape.goals import GoalSet

    heights = np.full((1, 32, 32), 0.06)
    heights[0, 3:12, 3:12] = 0.055  # in the corner: a -3 shift leaves the central window
    corner = GoalSet(heights, ["user"], [-1], [{}], 0.01, 0.06)
    with pytest.raises(ConfigError, match="goal 0 .* central 26 x 26 cells under a \\+-3-cell"):
        SandShapingEnv(goals=corner)
    SandShapingEnv(goals=corner, config=EnvConfig(max_shift=0, goal_window=32))


@pytest.mark.parametrize(
    "action",
    [
        np.zeros((1, 3)),
        np.zeros((3, 1)),
        np.zeros(2),
        np.array([0.1, np.nan, 0.0]),
        np.array([np.inf, 0, 0]),
        ["a", "b", "c"],
        None,
        np.zeros(4),
    ],
)
def test_bad_actions_are_refused_before_any_state_changes(small_goals, action):
    env = SandShapingEnv(goals=small_goals)
    obs, _ = env.reset(seed=2)
    heights = env.core.sim.heights.copy()
    with pytest.raises(ConfigError, match="actions must"):
        env.step(action)
    np.testing.assert_array_equal(env.core.sim.heights, heights)
    assert env.core.steps[0] == 0
    for key, value in env.core.observe().items():
        np.testing.assert_array_equal(value[0], obs[key])
    _, reward, *_, info = env.step(np.zeros(3, dtype=np.float32))  # still works
    assert np.isfinite(reward) and np.isfinite(info["distance_to_goal_m"])
    env.reset(seed=3)


def test_step_before_reset_raises(small_goals):
    with pytest.raises(ConfigError, match=r"reset\(\) the environment before step\(\)"):
        SandShapingEnv(goals=small_goals).step(np.zeros(3, dtype=np.float32))


@pytest.mark.parametrize(
    "options, message",
    [
        ({"episode": "bogus"}, "'episode' must be an EpisodeSpec, got str"),
        ({"episod": None}, "unknown reset options"),
        ({"episode": EpisodeSpec(99, (0, 0), np.zeros(3))}, r"goal_index must be .* \[0, 9\)"),
        ({"episode": EpisodeSpec(0, (9, 0), np.zeros(3))}, "shift must be two integers"),
        ({"episode": EpisodeSpec(0, (0, 0), np.array([0.1, np.nan, 0.1]))}, "ee_start"),
    ],
)
def test_bad_reset_options_are_config_errors(small_goals, options, message):
    env = SandShapingEnv(goals=small_goals)
    with pytest.raises(ConfigError, match=message):
        env.reset(options=options)
    env.reset(seed=0)  # the env still works


def test_goals_must_match_the_sand_config(small_goals):
    big = GoalSet(
        np.full((2, 64, 64), 0.06), ["user", "user"], [1, 2], [{}, {}], cell_size=0.01, h0=0.06
    )
    with pytest.raises(ConfigError, match="grid 64 x 64 cells vs 32 x 32"):
        SandShapingEnv(goals=big)
    with pytest.raises(ConfigError, match="h0 6 cm vs 5 cm"):
        SandShapingEnv(EnvConfig(sand=SandConfig(h0=0.05)), goals=small_goals)
    with pytest.raises(ConfigError, match="cell size 1 cm vs 0.5 cm"):
        SandShapingVecEnv(
            2,
            EnvConfig(sand=SandConfig(grid_shape=(64, 64), cell_size=0.005, sweep_step=0.002)),
            goals=small_goals,
        )
    with pytest.raises(ConfigError, match="sand_config_for"):
        evaluate("rand", big, env_config=EnvConfig())
    env = SandShapingEnv(EnvConfig(sand=sand_config_for(small_goals)), goals=small_goals)
    assert env.config.sand.grid_shape == (32, 32)


def test_env_config_defaults_come_from_the_goal_rules():
    assert (EnvConfig().max_shift, EnvConfig().goal_window) == (MAX_SHIFT, PLACEMENT_WINDOW)
    for field in ("max_steps", "max_shift", "goal_window"):
        with pytest.raises(ConfigError, match=f"{field} must be an integer"):
            EnvConfig(**{field: 2.5})
