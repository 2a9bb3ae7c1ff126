"""make_viable, viability_report and the single-stroke rule."""

from __future__ import annotations

import numpy as np
import pytest
from goal_helpers import pit
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from sandshape.goals import (
    goal_rule_violations,
    is_single_stroke,
    is_viable,
    make_viable,
    viability_report,
)
from sandshape.sim import SandConfig


def brute_force_viable(heights: np.ndarray, config: SandConfig) -> np.ndarray:
    """h'(i) = max_j h(j) - s d(i, j), d the octile (8-neighbour path) distance in cells."""
    rows, cols = heights.shape
    ii, jj = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    dy = np.abs(ii.reshape(-1, 1) - ii.reshape(1, -1))
    dx = np.abs(jj.reshape(-1, 1) - jj.reshape(1, -1))
    d = np.sqrt(2) * np.minimum(dy, dx) + np.abs(dy - dx)
    return (heights.reshape(1, -1) - config.max_step_orthogonal * d).max(axis=1).reshape(rows, cols)


small = SandConfig(grid_shape=(7, 9))


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (7, 9), elements=st.floats(0.0, 0.06)))
def test_make_viable_is_the_exact_smallest_raise(heights):
    viable = make_viable(heights, small)
    np.testing.assert_allclose(viable, brute_force_viable(heights, small), atol=1e-12)
    assert (viable >= heights).all()
    assert viable.max() == heights.max()
    assert is_viable(viable, small)
    np.testing.assert_array_equal(make_viable(viable, small), viable)  # idempotent


def test_make_viable_walls_slope_inward_from_the_rim(config):
    heights = make_viable(pit(config, slice(10, 20), slice(10, 20), 0.03), config)
    s = config.max_step_orthogonal
    depth = config.h0 - heights[15, 10:20]
    # Rim cell one step deep, then one step per cell inward, capped by the drawn depth.
    np.testing.assert_allclose(depth[:5], s * np.arange(1, 6))
    np.testing.assert_allclose(depth, depth[::-1])
    assert (heights[:, :10] == config.h0).all()  # nothing outside the pit changes


def test_make_viable_batches_like_single_maps(config):
    rng = np.random.default_rng(1)
    batch = config.h0 - rng.uniform(0, 0.02, (3, 32, 32))
    stacked = make_viable(batch, config)
    for k in range(3):
        np.testing.assert_array_equal(stacked[k], make_viable(batch[k], config))


def test_steeper_repose_angle_allows_deeper_pits():
    shallow, steep = SandConfig(repose_angle_deg=20), SandConfig(repose_angle_deg=40)
    raw = pit(shallow, slice(12, 20), slice(12, 20), 0.03)
    assert make_viable(raw, steep).min() < make_viable(raw, shallow).min()


def test_viability_report_numbers(config):
    raw = pit(config, slice(14, 17), slice(14, 17), 0.02)
    report = viability_report(raw, config)
    assert not report.viable
    # Worst step: 20 mm against an orthogonal limit of 5.77 mm.
    assert report.max_excess == pytest.approx(0.02 - config.max_step_orthogonal)
    # 3x3 pit: 12 orthogonal rim pairs; diagonal: 3 per corner cell + 2 per edge cell.
    assert report.violating_pairs == 12 + 4 * 3 + 4 * 2
    expected_fill = (make_viable(raw, config) - raw).sum() * config.cell_size**2
    assert report.fill_volume == pytest.approx(expected_fill)
    assert "not viable" in report.summary()
    good = viability_report(make_viable(raw, config), config)
    assert good.viable and good.fill_volume == 0 and good.violating_pairs == 0
    assert good.summary().startswith("viable")


def test_single_stroke_rule():
    c = 0.01
    strip = np.zeros((32, 32), bool)
    strip[15:17, 5:25] = True  # 2 cells wide: one pass of the 2 cm tool
    assert is_single_stroke(strip, c)
    wide = np.zeros((32, 32), bool)
    wide[15:18, 5:25] = True  # 3 cells wide: needs two passes
    assert not is_single_stroke(wide, c)
    diagonal = np.eye(32, dtype=bool) | np.eye(32, k=1, dtype=bool)
    assert is_single_stroke(diagonal, c)  # a diagonal stroke sweeps 2.8 cm across
    square = np.zeros((32, 32), bool)
    square[14:17, 14:17] = True
    assert not is_single_stroke(square, c)
    assert is_single_stroke(square, c, tool_size=(0.04, 0.04))


def test_goal_rules_catch_each_problem(config):
    good = make_viable(pit(config, slice(13, 18), slice(13, 18), 0.01), config)
    assert goal_rule_violations(good, config) == []
    assert "empty" in goal_rule_violations(np.full((32, 32), config.h0), config)[0]
    steep = pit(config, slice(13, 18), slice(13, 18), 0.01)
    assert any("not viable" in p for p in goal_rule_violations(steep, config))
    big = make_viable(pit(config, slice(10, 22), slice(10, 22), 0.01), config)
    assert any("more than 100 mm" in p for p in goal_rule_violations(big, config))
    # At 30 deg a viable 10-cell pit is at most 5 x 5.77 mm deep; at 45 deg it can pass 3 cm.
    steep_sand = SandConfig(repose_angle_deg=45)
    deep = make_viable(pit(config, slice(11, 21), slice(11, 21), 0.04), steep_sand)
    assert any("deep" in p for p in goal_rule_violations(deep, steep_sand))
    thin = make_viable(pit(config, slice(15, 17), slice(12, 20), 0.005), config)
    assert any("one straight stroke" in p for p in goal_rule_violations(thin, config))
    off = make_viable(pit(config, slice(4, 9), slice(13, 18), 0.01), config)
    assert any("window" in p for p in goal_rule_violations(off, config))
