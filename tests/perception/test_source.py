"""The ``H^R`` height source: protocol, noise seeding, batching, and the env driven by it."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.perception import NoiseConfig, PerceptionConfig, ReconstructedHeights
from sandshape.perception.noise import apply_depth_noise
from sandshape.sim import SandSim


def noisy_config() -> EnvConfig:
    """An env config whose reconstructed heights carry the default camera noise."""
    config = EnvConfig(height_source="reconstructed:noise=on")
    assert config.height_source_config() == PerceptionConfig(noise=NoiseConfig())
    return config


def sim_with_tool(batch, pos=(0.16, 0.16, 0.05)):
    sim = SandSim(EnvConfig().sand, batch)
    sim.step(np.tile(np.asarray(pos), (batch, 1)))
    return sim


def test_without_perception_settings_it_uses_the_defaults_and_sees_the_bed():
    source = ReconstructedHeights(EnvConfig(), 2)
    assert source.config == PerceptionConfig()
    sim = SandSim(EnvConfig().sand, 2)
    heights = source.observe(sim)  # no tool placed yet: nothing occludes
    assert heights.shape == (2, 32, 32)
    assert np.abs(heights - sim.heights).max() < 1e-6
    assert source.last.observed.all()


def test_the_tool_in_the_sand_hides_its_footprint():
    sim = sim_with_tool(1)
    source = ReconstructedHeights(EnvConfig(), 1)
    heights = source.observe(sim)
    footprint = sim.tool_mask()[0]
    assert not source.last.observed[0][footprint].any()
    assert np.allclose(heights[0][footprint], sim.config.h0)  # constant fill, as the paper
    seen = source.last.observed[0]
    # where the sand is seen away from the tool's berm, H^R is H^P
    flat = seen & (np.abs(sim.heights[0] - sim.config.h0) < 1e-12)
    assert flat.sum() > 900
    assert np.abs(heights[0][flat] - sim.config.h0).max() < 1e-3


def test_noise_is_seeded_per_episode_and_independent_of_batching():
    config = noisy_config()
    pair = ReconstructedHeights(config, 2)
    pair.reset([np.random.default_rng(7), np.random.default_rng(8)], np.array([0, 1]))
    alone = ReconstructedHeights(config, 1)
    alone.reset([np.random.default_rng(8)], np.array([0]))
    sim2, sim1 = sim_with_tool(2), sim_with_tool(1)
    for _ in range(2):  # two frames: the frame counter advances the draws alike
        h2 = pair.observe(sim2)
        h1 = alone.observe(sim1)
    assert np.array_equal(h2[1], h1[0])
    assert not np.array_equal(h2[0], h2[1])  # other seed, other noise
    again = ReconstructedHeights(config, 1)
    again.reset([np.random.default_rng(8)], np.array([0]))
    first = again.observe(sim1)
    assert not np.array_equal(first, h1)  # frame 0 differs from frame 1
    assert np.abs(first - sim1.heights).max() > 0


def test_reset_needs_one_generator_per_index():
    source = ReconstructedHeights(EnvConfig(), 2)
    with pytest.raises(ValueError, match="one generator per index"):
        source.reset([np.random.default_rng(0)], np.array([0, 1]))


def test_depth_noise_follows_its_laws():
    depth = np.full((1, 200, 500), 0.5, dtype=np.float32)
    sigma_only = NoiseConfig(depth_sigma_coeff=0.004, dropout=0.0, flying_prob=0.0)
    noisy = apply_depth_noise(depth, sigma_only, np.array([1], np.uint64), np.array([0], np.uint64))
    assert np.std(noisy - 0.5) == pytest.approx(0.004 * 0.25, rel=0.03)
    assert abs(np.mean(noisy - 0.5)) < 1e-5
    far = apply_depth_noise(
        depth * 2, sigma_only, np.array([1], np.uint64), np.array([0], np.uint64)
    )
    assert np.std(far - 1.0) == pytest.approx(4 * np.std(noisy - 0.5), rel=0.05)  # ~ depth^2
    drop = NoiseConfig(depth_sigma_coeff=0.0, dropout=0.1, flying_prob=0.0)
    dropped = apply_depth_noise(depth, drop, np.array([1], np.uint64), np.array([0], np.uint64))
    assert np.isnan(dropped).mean() == pytest.approx(0.1, abs=0.005)
    # flying pixels appear only at depth edges, between the two sides
    step = depth.copy()
    step[:, :, 250:] = 0.6
    fly = NoiseConfig(depth_sigma_coeff=0.0, dropout=0.0, flying_prob=1.0)
    flown = apply_depth_noise(step, fly, np.array([1], np.uint64), np.array([0], np.uint64))
    changed = flown != step
    assert changed[:, :, 249:251].mean() == 1.0 and not changed[:, :, :249].any()
    assert np.all((flown >= 0.5) & (flown <= 0.6))


def test_the_env_runs_on_reconstructed_heights():
    config = EnvConfig()
    batch = 4
    core = ShapingCore(EnvConfig(height_source="reconstructed"), batch)
    assert isinstance(core.height_source, ReconstructedHeights)
    privileged = ShapingCore(config, batch)
    rng = np.random.default_rng(0)
    goals = np.full((batch, 32, 32), config.sand.h0)
    goals[:, 12:18, 12:18] -= 0.01
    start = np.tile([0.15, 0.15, 0.09], (batch, 1))
    obs = core.reset(goals, start)
    privileged.reset(goals, start)
    for _ in range(6):
        actions = rng.uniform(-1, 1, (batch, 3))
        actions[:, 2] = -0.5
        obs, reward, _, info = core.step(actions)
        obs_p, reward_p, _, _ = privileged.step(actions)
        # the sand and the rewards are the simulator's: only the observation differs
        assert np.array_equal(core.sim.heights, privileged.sim.heights)
        assert np.array_equal(reward, reward_p)
    assert obs["height_diff"].shape == obs_p["height_diff"].shape
    assert np.abs(obs["height_diff"]).max() <= 1.0
    assert not np.array_equal(obs["height_diff"], obs_p["height_diff"])  # the tool occludes
