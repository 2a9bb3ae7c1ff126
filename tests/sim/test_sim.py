"""SandSim: state, batching, resets and the invariants of long random trajectories."""

from __future__ import annotations

import numpy as np
import pytest
from sim_checks import random_walk, slope_excess, sub_slope_excess

from sandshape.errors import ConfigError
from sandshape.sim import SandConfig, SandSim
from sandshape.sim.sim import PARALLEL_MIN_BATCH


def run(sim: SandSim, trajectory: np.ndarray) -> None:
    for pos in trajectory:
        sim.step(pos)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_trajectories_conserve_volume_stay_positive_and_stable(seed, config):
    rng = np.random.default_rng(seed)
    batch = 4
    sim = SandSim(config, batch)
    sim.reset()
    volume0 = sim.volume()
    for _episode in range(5):
        for pos in random_walk(rng, batch, 40, config):
            sim.step(pos)
            heights = sim.heights
            assert heights.min() >= 0.0
            grid = config.computing_grid()
            for b in range(batch):
                # settled on the sub-cells the tool leaves free
                assert sub_slope_excess(sim, b) <= grid.settle_tol + 1e-12
            # every kernel call relies on its scratch being all zero on entry
            for scratch in (sim._down, sim._up, sim._pairs, sim._delta):
                assert not scratch.any()
    drift = np.abs(sim.volume() - volume0) / volume0
    assert drift.max() <= 1e-9
    assert np.abs(sim.heights - config.h0).max() > 0.01  # the tool really shaped the sand


def test_deterministic(config):
    trajectory = random_walk(np.random.default_rng(3), 2, 40, config)
    first, second = SandSim(config, 2), SandSim(config, 2)
    run(first, trajectory)
    run(second, trajectory)
    assert np.array_equal(first.heights, second.heights)
    assert np.array_equal(first.tool_pos, second.tool_pos)


@pytest.mark.parametrize("batch", [3, PARALLEL_MIN_BATCH + 3])
def test_batch_equals_separate_simulators_bitwise(batch, config):
    trajectory = random_walk(np.random.default_rng(4), batch, 40, config)
    together = SandSim(config, batch)
    run(together, trajectory)
    for b in range(batch):
        alone = SandSim(config, 1)
        run(alone, trajectory[:, b : b + 1])
        assert np.array_equal(together.heights[b], alone.heights[0])
        assert np.array_equal(together.tool_pos[b], alone.tool_pos[0])
        assert np.array_equal(together.tool_mask()[b], alone.tool_mask()[0])
        assert together.in_sand()[b] == alone.in_sand()[0]


def test_partial_reset_touches_only_the_given_boxes(config):
    trajectory = random_walk(np.random.default_rng(6), 3, 20, config)
    sim = SandSim(config, 3)
    run(sim, trajectory)
    before = sim.heights.copy()
    pos_before = sim.tool_pos
    sim.reset(env_indices=np.array([1]))
    assert np.array_equal(sim.heights[[0, 2]], before[[0, 2]])
    assert np.all(sim.heights[1] == config.h0)
    assert np.isnan(sim.tool_pos[1]).all()
    assert np.array_equal(sim.tool_pos[[0, 2]], pos_before[[0, 2]])
    assert not sim.tool_mask()[1].any()
    # given heights for the reset boxes only
    bump = np.full((2, *config.grid_shape), 0.05)
    sim.reset(bump, env_indices=np.array([0, 2]))
    assert np.all(sim.heights[[0, 2]] == 0.05)
    assert np.all(sim.heights[1] == config.h0)


def test_step_after_reset_places_without_sweeping(config):
    sim = SandSim(config, 1)
    sim.step(np.array([[0.05, 0.16, 0.10]]))  # above the sand on the left
    sim.reset()
    sim.step(np.array([[0.25, 0.16, 0.08]]))  # placed above the sand on the right
    assert np.all(sim.heights == config.h0)  # no trench was swept in between
    assert np.allclose(sim.tool_pos, [[0.25, 0.16, 0.08]])
    assert not sim.in_sand()[0]


def test_reset_with_unstable_heights_collapses_on_next_step(config):
    heights = np.full(config.grid_shape, config.h0)
    heights[5, 5] = 0.15
    sim = SandSim(config, 1)
    sim.reset(heights)
    assert np.array_equal(sim.heights[0], heights)  # taken as given
    sim.step(np.array([[0.25, 0.25, 0.15]]))  # far away, out of the sand
    assert slope_excess(sim.heights[0], config) <= config.settle_tol + 1e-12
    assert np.isclose(sim.heights.sum(), heights.sum(), rtol=1e-12, atol=0)


def test_heights_view_is_read_only(config):
    sim = SandSim(config, 2)
    with pytest.raises(ValueError):
        sim.heights[0, 0, 0] = 1.0
    assert sim.heights.shape == (2, *config.grid_shape) and sim.heights.dtype == np.float64


@pytest.mark.parametrize(
    "kwargs",
    [
        {"grid_shape": (2, 32)},
        {"cell_size": 0.0},
        {"h0": 0.3},
        {"repose_angle_deg": 90.0},
        {"tool_size": (0.02, -0.01)},
        {"relax_tol": -1.0},
        {"relax_max_iter": 0},
        {"sweep_step": 0.006},
    ],
)
def test_invalid_configs_rejected(kwargs):
    with pytest.raises(ConfigError) as info:
        SandConfig(**kwargs)
    assert isinstance(info.value, ValueError)


def test_invalid_calls_rejected(config):
    with pytest.raises(ConfigError):
        SandSim(config, 0)
    sim = SandSim(config, 2)
    with pytest.raises(ConfigError):
        sim.step(np.zeros((1, 3)))
    with pytest.raises(ConfigError):
        sim.step(np.array([[0.1, 0.1, np.nan], [0.1, 0.1, 0.1]]))
    with pytest.raises(ConfigError):
        sim.reset(np.full((3, 3), 0.06))
    with pytest.raises(ConfigError):
        sim.reset(np.full(config.grid_shape, config.max_height + 0.01))
    with pytest.raises(ConfigError):
        sim.reset(np.full(config.grid_shape, -0.01))
    with pytest.raises(ConfigError):
        sim.reset(env_indices=np.array([5]))
    assert np.all(sim.heights == config.h0)  # a rejected call changed nothing
