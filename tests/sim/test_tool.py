"""The tool: footprint, press, stroke, floor and the box edges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from sim_checks import slope_excess, sub_slope_excess

from sandshape.sim import SandConfig, SandSim, coverage

CONFIG = SandConfig()
TOL = CONFIG.settle_tol + 1e-12


def place(sim: SandSim, x: float, y: float, z: float) -> None:
    sim.step(np.array([[x, y, z]]))


def expected_mask(x: float, y: float, config: SandConfig) -> np.ndarray:
    """Cells whose centres lie in the half-open tool rectangle (plain NumPy)."""
    rows, cols = config.grid_shape
    cx = (np.arange(cols) + 0.5) * config.cell_size
    cy = (np.arange(rows) + 0.5) * config.cell_size
    sx, sy = config.tool_size
    in_x = (cx >= x - sx / 2) & (cx < x + sx / 2)
    in_y = (cy >= y - sy / 2) & (cy < y + sy / 2)
    return in_y[:, None] & in_x[None, :]


@settings(max_examples=200, deadline=None)
@given(x=st.floats(0.01, 0.31), y=st.floats(0.01, 0.31))
def test_two_cm_tool_covers_exactly_two_by_two_cells(x, y):
    """2 x 2 cells, but 3 along an axis where the tool is centred on a cell (the half-covered
    cells on both sides then tie at exactly one half, and ties count)."""
    sim = SandSim(CONFIG, 1)
    place(sim, x, y, 0.15)
    mask = sim.tool_mask()[0]
    rows, cols = np.nonzero(mask)

    def cells_along(coordinate: float) -> int:
        offset = coordinate / CONFIG.cell_size % 1.0
        return 3 if abs(offset - 0.5) < 1e-9 else 2

    assert np.ptp(rows) + 1 == cells_along(y) and np.ptp(cols) + 1 == cells_along(x)
    assert mask.sum() == cells_along(x) * cells_along(y)
    centres_x = (cols + 0.5) * CONFIG.cell_size
    centres_y = (rows + 0.5) * CONFIG.cell_size
    assert np.all(np.abs(centres_x - x) <= 0.01 + 1e-12)
    assert np.all(np.abs(centres_y - y) <= 0.01 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-0.05, 0.37), y=st.floats(-0.05, 0.37))
@example(x=0.25, y=0.125)  # a tool edge on cell centres along y: 2 x 3 cells
@example(x=0.255, y=0.125)  # along both axes: 3 x 3 cells
def test_footprint_is_only_the_inside_part(x, y):
    sim = SandSim(CONFIG, 1)
    place(sim, x, y, 0.15)
    mask = sim.tool_mask()[0]
    expected = expected_mask(x, y, CONFIG)
    # the kernel counts whole cells from the lower edge; they agree except when an edge sits
    # on a cell centre to the last bit, so compare counts and containment with a margin
    # at most 3 cells per axis: a tool edge exactly on a cell centre counts that cell (a tie)
    assert mask.sum() <= 9
    if not np.array_equal(mask, expected):
        shifts = [(dx, dy) for dx in (-1e-9, 1e-9) for dy in (-1e-9, 1e-9)]
        near = np.any([expected_mask(x + dx, y + dy, CONFIG) for dx, dy in shifts], axis=0)
        assert np.all(mask <= near)


def test_vertical_press_leaves_a_hole_and_a_raised_ring_all_round():
    sim = SandSim(CONFIG, 1)
    volume0 = sim.volume()
    place(sim, 0.16, 0.16, 0.10)
    sim.step(np.array([[0.16, 0.16, 0.03]]))  # press 3 cm into the 6 cm bed
    heights = sim.heights[0]
    mask = sim.tool_mask()[0]
    assert sim.in_sand()[0]
    assert np.allclose(heights[mask], 0.03)  # tool bottom
    ring = np.zeros_like(mask)
    ring[13:19, 13:19] = True  # 14..17 is the footprint (15, 16) grown by 2
    ring[14:18, 14:18] = False
    inner = np.zeros_like(mask)
    inner[14:18, 14:18] = True
    inner &= ~mask
    assert np.all(heights[inner] > CONFIG.h0 + 0.003)  # rim raised on every side
    assert np.all(heights[inner] >= heights[ring].max() - 1e-12)
    # the rim is symmetric: a vertical press favours no direction
    assert np.allclose(heights, heights[::-1, ::-1], atol=1e-9)
    assert abs(sim.volume()[0] - volume0[0]) <= 1e-12 * volume0[0]
    # lifting: the hole walls collapse to the repose angle, a hole below h0 remains
    sim.step(np.array([[0.16, 0.16, 0.10]]))
    heights = sim.heights[0]
    assert not sim.in_sand()[0]
    assert heights[15:17, 15:17].max() < CONFIG.h0 - 0.004
    assert heights[15:17, 15:17].max() < heights[inner].min()  # a pit, lowest at its centre
    for side in (heights[13, 14:18], heights[18, 14:18], heights[14:18, 13], heights[14:18, 18]):
        assert side.min() > CONFIG.h0 + 0.001  # the rim stays raised all round
    assert slope_excess(heights, CONFIG) <= TOL
    assert abs(sim.volume()[0] - volume0[0]) <= 1e-12 * volume0[0]


def stroke(sim: SandSim, depth: float, x_from: float, x_to: float, y: float, step: float) -> None:
    z = CONFIG.h0 - depth
    place(sim, x_from, y, CONFIG.h0 + 0.02)
    sim.step(np.array([[x_from, y, z]]))
    for x in np.arange(x_from + step, x_to + 1e-9, step):
        sim.step(np.array([[x, y, z]]))


def test_horizontal_stroke_ploughs_trench_berm_and_collapsed_walls():
    sim = SandSim(CONFIG, 1)
    volume0 = sim.volume()[0]
    stroke(sim, 0.03, 0.06, 0.22, 0.16, step=0.04)
    at_end = sim.heights[0].copy()
    # berm in front of the tool (x beyond 0.23 m, rows of the path), higher than h0
    front = at_end[14:18, 23:26]
    assert front.max() > CONFIG.h0 + 0.005
    # walls beside the tool behind it already collapsed to the repose angle
    assert sub_slope_excess(sim) <= CONFIG.computing_grid().settle_tol + 1e-12
    sim.step(np.array([[0.22, 0.16, 0.12]]))  # lift out
    heights = sim.heights[0]
    assert not sim.in_sand()[0]
    assert slope_excess(heights, CONFIG) <= TOL
    # trench along the path (rows 15, 16; columns 6..17; the end fills from the berm)
    path = heights[15:17, 6:18]
    assert path.max() < CONFIG.h0 - 0.005
    # even depth along the path: no row of holes separated by ridges (the first column, where
    # the tool was pressed in, takes sand back from the press rim)
    assert np.abs(np.diff(path[:, 1:], axis=1)).max() < 0.001
    # sand was pushed aside and ahead: levees beside the trench (their crests two to three
    # cells out, where the 30 degree walls of the 3 cm cut end), the berm beyond its end
    for levee in (heights[11:14, 8:19], heights[17:20, 8:19]):
        crest = levee.max(axis=0)
        assert crest.min() > CONFIG.h0 and crest[4:].min() > CONFIG.h0 + 0.003
    assert heights[14:18, 23:26].max() > CONFIG.h0 + 0.005
    assert abs(heights.sum() * CONFIG.cell_size**2 - volume0) <= 1e-12 * volume0


def test_fast_stroke_equals_a_continuous_trench():
    """One 16 cm move is swept in half-cell sub-steps: the same trench as many short moves."""
    fast, slow = SandSim(CONFIG, 1), SandSim(CONFIG, 1)
    stroke(fast, 0.02, 0.08, 0.24, 0.10, step=0.16)
    stroke(slow, 0.02, 0.08, 0.24, 0.10, step=0.005)
    for sim in (fast, slow):
        sim.step(np.array([[0.24, 0.10, 0.12]]))
    trench = fast.heights[0][9:11, 7:22]
    assert trench.max() < CONFIG.h0 - 0.003
    assert np.abs(np.diff(trench, axis=1)).max() < 0.003  # continuous, no ridges
    # the same as many short moves, up to where each stroke ended its last sub-step
    assert np.abs(fast.heights[0][:, :21] - slow.heights[0][:, :21]).max() < 0.001


def test_the_trailing_side_receives_nothing():
    sim = SandSim(CONFIG, 1)
    place(sim, 0.10, 0.16, 0.05)  # press 1 cm
    pressed = sim.heights[0].copy()
    sim.step(np.array([[0.104, 0.16, 0.05]]))  # 4 mm forward: one sub-step, same footprint
    moved = sim.heights[0]
    assert np.array_equal(moved[:, :8], pressed[:, :8])  # behind: untouched


@pytest.mark.parametrize("z", [0.0, -0.05])
def test_pressing_to_the_floor_loses_no_sand_and_z_clamps(z):
    sim = SandSim(CONFIG, 1)
    volume0 = sim.volume()[0]
    place(sim, 0.16, 0.16, 0.10)
    sim.step(np.array([[0.16, 0.16, z]]))
    assert sim.tool_pos[0, 2] == 0.0
    assert np.all(sim.heights[0][sim.tool_mask()[0]] == 0.0)
    assert sim.in_sand()[0]
    assert abs(sim.volume()[0] - volume0) <= 1e-12 * volume0
    sim.step(np.array([[0.20, 0.16, z]]))  # plough along the floor
    assert sim.tool_pos[0, 2] == 0.0
    assert sim.heights.min() >= 0.0
    assert abs(sim.volume()[0] - volume0) <= 1e-12 * volume0


def test_pressing_into_a_corner_keeps_the_sand_in_the_box():
    sim = SandSim(CONFIG, 1)
    volume0 = sim.volume()[0]
    place(sim, 0.01, 0.01, 0.10)
    sim.step(np.array([[0.01, 0.01, 0.0]]))
    sim.step(np.array([[-0.005, -0.005, 0.0]]))  # into the walls: nothing ahead can receive
    assert sim.heights.min() >= 0.0
    assert abs(sim.volume()[0] - volume0) <= 1e-12 * volume0


def test_tool_outside_the_box_does_nothing():
    sim = SandSim(CONFIG, 1)
    place(sim, -0.10, 0.16, 0.0)
    sim.step(np.array([[-0.10, 0.40, 0.0]]))
    sim.step(np.array([[0.45, 0.40, 0.0]]))
    assert np.all(sim.heights == CONFIG.h0)
    assert not sim.tool_mask().any()
    assert not sim.in_sand()[0]
    assert np.allclose(sim.tool_pos, [[0.45, 0.40, 0.0]])


def test_half_outside_tool_acts_only_inside():
    sim = SandSim(CONFIG, 1)
    volume0 = sim.volume()[0]
    place(sim, 0.0, 0.16, 0.10)  # centred on the wall x = 0
    sim.step(np.array([[0.0, 0.16, 0.03]]))
    mask = sim.tool_mask()[0]
    assert mask.sum() == 2 and mask[:, 0].sum() == 2
    assert np.allclose(sim.heights[0][mask], 0.03)
    assert abs(sim.volume()[0] - volume0) <= 1e-12 * volume0


def test_tool_above_the_sand_is_not_in_it():
    sim = SandSim(CONFIG, 1)
    place(sim, 0.16, 0.16, CONFIG.h0 + 0.001)
    assert not sim.in_sand()[0]
    sim.step(np.array([[0.16, 0.16, CONFIG.h0 - 0.001]]))
    assert sim.in_sand()[0]


def test_no_sand_ever_rises_into_the_tool():
    """Sliding through its own trench, past berms, the tool body stays free of sand.

    Regression: footprint cells already dug below the tool bottom were not obstacles, so the
    berm avalanched into them and the tool ended up standing inside sand it never displaced.
    Cells wholly under the tool stay at or below its bottom; a cell partly under it holds the
    uncovered part's sand too, so its mean stays below ``a * bottom + (1 - a) * max_height``.
    """
    rng = np.random.default_rng(5)
    sim = SandSim(SandConfig(), batch_size=8)
    sim.reset()
    pos = np.column_stack([rng.uniform(0.1, 0.22, (8, 2)), np.full(8, 0.08)])
    sim.step(pos)
    for _ in range(120):
        step = rng.uniform(-0.02, 0.02, (8, 3))
        step[:, 2] *= 0.5
        pos = np.clip(pos + step, [0.03, 0.03, 0.035], [0.29, 0.29, 0.08])
        sim.step(pos)
        mask = sim.tool_mask()
        bottom = sim.tool_pos[:, 2, None, None]
        cover = np.stack([coverage(x, y, sim.config) for x, y, _ in sim.tool_pos])
        full = cover == 1.0
        assert full.sum() >= 8 and np.all(mask[full])  # >= 1 cell per box (2 cm tool)
        assert np.all((sim.heights <= bottom + 1e-12)[full])


def test_a_tool_in_its_own_trench_is_immersed_but_not_touching():
    sim = SandSim(CONFIG, batch_size=1)
    sim.reset()
    place(sim, 0.16, 0.16, 0.05)
    assert sim.in_sand()[0] and sim.immersed()[0]
    sim.step(np.array([[0.16, 0.16, 0.052]]))  # lifted 2 mm, still inside its hole
    assert not sim.in_sand()[0] and sim.immersed()[0]
    sim.step(np.array([[0.16, 0.16, 0.09]]))  # above the rim: out of the sand
    assert not sim.in_sand()[0] and not sim.immersed()[0]
