"""relax(): the angle-of-repose settling on its own."""

from __future__ import annotations

import numpy as np
import pytest
from sim_checks import slope_excess

from sandshape.errors import ConfigError
from sandshape.sim import SandConfig, relax


def spiky_field(rng: np.random.Generator, shape=(32, 32)) -> np.ndarray:
    heights = np.full(shape, 0.06)
    spikes = rng.random(shape) < 0.05
    heights[spikes] = rng.uniform(0.08, 0.20, spikes.sum())
    holes = rng.random(shape) < 0.05
    heights[holes] = 0.0
    return heights


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_spiky_field_settles_stable_with_same_volume(seed, config):
    heights = spiky_field(np.random.default_rng(seed))
    settled = relax(heights, None, config)
    assert settled is not heights and settled.shape == heights.shape
    assert abs(settled.sum() - heights.sum()) <= 1e-12 * heights.sum()
    assert settled.min() >= 0.0
    assert slope_excess(settled, config) <= config.settle_tol + 1e-12
    assert slope_excess(heights, config) > 0.01  # the input really was unstable


def test_single_column_collapses_into_a_cone(config):
    heights = np.zeros((21, 21))
    heights[10, 10] = 0.2
    settled = relax(heights, None, config)
    assert settled.min() >= 0.0
    assert np.isclose(settled.sum(), 0.2)
    assert settled[10, 10] == settled.max() < 0.2
    assert np.allclose(settled, settled.T, atol=1e-12)  # synchronous sweeps: no drift
    assert slope_excess(settled, config) <= config.settle_tol + 1e-12


def test_stable_field_is_left_unchanged(config):
    ramp = np.tile(np.arange(32) * 0.9 * config.max_step_orthogonal, (32, 1)) * 0.7
    assert np.array_equal(relax(ramp, None, config), ramp)


def test_obstacle_cells_do_not_exchange(config):
    heights = np.full((9, 9), 0.02)
    heights[4, 4] = 0.15
    obstacle = np.zeros((9, 9), dtype=bool)
    obstacle[4, 4] = True
    settled = relax(heights, obstacle, config)
    assert np.array_equal(settled, heights)
    heights[4, 5] = 0.10  # next to the obstacle: flows only to free cells
    settled = relax(heights, obstacle, config)
    assert settled[4, 4] == 0.15
    assert np.isclose(settled.sum(), heights.sum(), rtol=1e-12, atol=0)
    assert slope_excess(settled, config, obstacle) <= config.settle_tol + 1e-12


def test_batched_input_equals_single_calls(config):
    rng = np.random.default_rng(5)
    stack = np.stack([spiky_field(rng) for _ in range(3)])
    settled = relax(stack, np.zeros(stack.shape, dtype=bool), config)
    for k in range(3):
        assert np.array_equal(settled[k], relax(stack[k], None, config))


def test_walls_are_closed(config):
    heights = np.zeros((8, 8))
    heights[0, 0] = 0.15  # against two walls
    settled = relax(heights, None, config)
    assert np.isclose(settled.sum(), 0.15, rtol=1e-12, atol=0)


@pytest.mark.parametrize(
    ("heights", "obstacle"),
    [
        (np.full(5, 0.06), None),
        (np.array([[0.06, -0.01], [0.0, 0.0]]), None),
        (np.array([[0.06, np.nan], [0.0, 0.0]]), None),
        (np.zeros((4, 4)), np.zeros((3, 3), dtype=bool)),
    ],
)
def test_invalid_input_rejected(heights, obstacle, config):
    with pytest.raises(ConfigError):
        relax(heights, obstacle, config)


def test_iteration_cap_stops_an_unconverged_field():
    capped = SandConfig(relax_max_iter=1)
    heights = np.zeros((15, 15))
    heights[7, 7] = 0.2
    settled = relax(heights, None, capped)
    assert np.isclose(settled.sum(), 0.2)  # still conserved, just not settled
    assert slope_excess(settled, capped) > 0.0
