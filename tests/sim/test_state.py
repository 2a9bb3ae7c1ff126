"""SandSim.get_state / set_state and SimState.select: exact snapshots for replay and rollouts."""

from __future__ import annotations

import numpy as np
import pytest
from sim_checks import random_walk

from sandshape.errors import ConfigError
from sandshape.sim import SandConfig, SandSim, SimState


def run(sim: SandSim, trajectory: np.ndarray) -> None:
    for pos in trajectory:
        sim.step(pos)


def test_replay_from_a_snapshot_is_bit_identical(config):
    walk = random_walk(np.random.default_rng(11), 3, 60, config)
    sim = SandSim(config, 3)
    run(sim, walk[:20])
    state = sim.get_state()
    run(sim, walk[20:])
    first = sim.heights.copy(), sim.tool_pos, sim.tool_mask(), sim.in_sand(), sim.immersed()
    assert not np.array_equal(first[0], state.heights)  # the tool really moved sand after it
    sim.set_state(state)
    assert np.array_equal(sim.heights, state.heights)
    run(sim, walk[20:])
    second = sim.heights, sim.tool_pos, sim.tool_mask(), sim.in_sand(), sim.immersed()
    for a, b in zip(first, second, strict=True):
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def test_snapshot_is_a_read_only_copy(config):
    sim = SandSim(config, 2)
    run(sim, random_walk(np.random.default_rng(2), 2, 10, config))
    state = sim.get_state()
    kept = state.heights.copy()
    run(sim, random_walk(np.random.default_rng(3), 2, 10, config))
    assert np.array_equal(state.heights, kept)
    with pytest.raises(ValueError):
        state.heights[0, 0, 0] = 1.0
    assert state.batch_size == 2 and state.grid_shape == config.grid_shape


def test_snapshot_of_a_fresh_sim_places_without_sweeping(config):
    sim = SandSim(config, 1)
    state = sim.get_state()  # before any step: the tool is not placed
    assert np.isnan(state.tool_pos).all()
    sim.step(np.array([[0.05, 0.16, 0.03]]))
    sim.set_state(state)
    sim.step(np.array([[0.25, 0.16, 0.10]]))
    assert np.all(sim.heights == config.h0)  # no trench swept from the old position


def test_select_replicates_boxes_for_rollouts(config):
    batch, k = 3, 4
    walk = random_walk(np.random.default_rng(5), batch, 50, config)
    sim = SandSim(config, batch)
    run(sim, walk[:25])
    index = np.repeat(np.arange(batch), k)
    wide = SandSim(config, batch * k)
    wide.set_state(sim.get_state().select(index))
    run(sim, walk[25:])
    run(wide, walk[25:, index])
    assert np.array_equal(wide.heights, sim.heights[index])
    assert np.array_equal(wide.tool_pos, sim.tool_pos[index])
    # and back: box b's first copy is box b again
    back = wide.get_state().select(np.arange(batch) * k)
    assert np.array_equal(back.heights, sim.get_state().heights)
    assert np.array_equal(back.obstacle, sim.get_state().obstacle)


def test_select_repeats_and_reorders(config):
    sim = SandSim(config, 3)
    run(sim, random_walk(np.random.default_rng(7), 3, 15, config))
    state = sim.get_state()
    picked = state.select(np.array([2, 0, 2, -1]))
    assert picked.batch_size == 4
    assert np.array_equal(picked.heights[0], state.heights[2])
    assert np.array_equal(picked.heights[1], state.heights[0])
    assert np.array_equal(picked.heights[3], state.heights[2])
    assert picked.cell_size == state.cell_size


@pytest.mark.parametrize("index", [np.array([3]), np.array([[0]]), np.array([0.5])])
def test_select_rejects_bad_indices(index, config):
    with pytest.raises(ConfigError):
        SandSim(config, 3).get_state().select(index)


def test_set_state_rejects_other_batch_or_grid(config):
    sim = SandSim(config, 2)
    with pytest.raises(ConfigError, match="batch size"):
        sim.set_state(SandSim(config, 3).get_state())
    with pytest.raises(ConfigError, match="grid"):
        sim.set_state(SandSim(SandConfig(grid_shape=(16, 32)), 2).get_state())
    with pytest.raises(ConfigError, match="grid"):
        fine = SandConfig(cell_size=0.005, grid_shape=config.grid_shape, sweep_step=0.0025)
        sim.set_state(SandSim(fine, 2).get_state())
    with pytest.raises(ConfigError, match="SimState"):
        sim.set_state(sim.heights)  # type: ignore[arg-type]
    assert isinstance(sim.get_state(), SimState)


def test_set_state_with_an_index_is_set_state_of_the_selection(config):
    sim = SandSim(config, 3)
    run(sim, random_walk(np.random.default_rng(8), 3, 20, config))
    state = sim.get_state()
    index = np.array([2, 0, 2, -1, 1])
    direct, selected = SandSim(config, 5), SandSim(config, 5)
    direct.set_state(state, index=index)
    selected.set_state(state.select(index))
    for name, value in vars(direct.get_state()).items():
        assert np.array_equal(value, getattr(selected.get_state(), name)), name
    walk = random_walk(np.random.default_rng(9), 5, 10, config)
    run(direct, walk)
    run(selected, walk)
    assert np.array_equal(direct.heights, selected.heights)


@pytest.mark.parametrize(
    "index",
    [np.array([0, 1]), np.array([[0, 1, 2]]), np.array([0.0, 1.0, 2.0]), np.array([0, 3, 1])],
)
def test_set_state_rejects_bad_indices(index, config):
    state = SandSim(config, 3).get_state()
    with pytest.raises(ConfigError, match="index"):
        SandSim(config, 3).set_state(state, index=index)
