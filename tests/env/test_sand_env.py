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
    ShapingReward,
)
from sandshape.env.observations import OBSERVATION_KEYS, denormalise_position


def test_gymnasium_env_checker(small_goals):
    gym_check_env(SandShapingEnv(goals=small_goals), skip_render_check=True)


def test_sb3_env_checker(small_goals):
    sb3_check_env(SandShapingEnv(goals=small_goals), warn=True)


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
    gym_check_env(SandShapingEnv(goals=small_goals, render_mode="rgb_array"))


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
