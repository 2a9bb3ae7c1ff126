"""Depth rendering + reconstruction on scenes whose answer is known by hand."""

from __future__ import annotations

import numpy as np
import pytest
from perception_helpers import SAND, hidden_fraction, pit

from sandshape.perception import (
    Binning,
    Camera,
    DepthRenderer,
    Fill,
    NoiseConfig,
    Occluders,
    Reconstructor,
    apply_depth_noise,
)

CAMERA = Camera.default(SAND)
RENDERER = DepthRenderer(CAMERA, SAND)
TOOL_SIZE = (0.02, 0.02)
TOOL_HEIGHT = 0.15
FLAT_TOL = 1e-6  # m: a flat bed comes back to float32 depth rounding (about 1e-8 m)


def reconstruct(heights, robot=None, **options):
    depth = RENDERER.render(heights, robot)
    return Reconstructor(RENDERER.camera, SAND, **options)(depth, robot)


def test_flat_bed_is_h0_everywhere_and_every_cell_is_resolved():
    heights = np.full((3, *SAND.grid_shape), SAND.h0)
    result = reconstruct(heights)
    assert np.abs(result.heights - SAND.h0).max() < FLAT_TOL
    # the default camera resolves every 1 cm cell: several pixels on even the farthest cells,
    # whose outer 3 mm along the walls (the wall margin) are dropped
    assert result.counts.min() >= 4
    assert result.counts[:, 1:-1, 1:-1].min() >= 6


def test_a_pit_is_found_at_its_cells_and_depth():
    depth = 0.010
    heights = pit(depth)
    result = reconstruct(heights)
    rebuilt = result.heights[0]
    # the surface runs through the cell centres: cells away from the rim are exact
    inner = rebuilt[13:17, 14:18]
    assert np.abs(inner - (SAND.h0 - depth)).max() < 2e-4
    outside = np.ones(SAND.grid_shape, dtype=bool)
    outside[11:19, 12:20] = False
    assert np.abs(rebuilt[outside] - SAND.h0).max() < FLAT_TOL
    # thresholding at half the depth gives exactly the pit's cells
    found = rebuilt < SAND.h0 - depth / 2
    assert np.array_equal(found, heights[0] < SAND.h0)


def test_min_mean_max_order_the_rim_cells():
    heights = pit(0.015)
    low = reconstruct(heights, binning=Binning.MIN).heights
    mean = reconstruct(heights, binning=Binning.MEAN).heights
    high = reconstruct(heights, binning=Binning.MAX).heights
    assert np.all(low <= mean + 1e-12) and np.all(mean <= high + 1e-12)
    # the wall away from the camera (beyond the y = L edge) faces it: the cell beyond the pit
    # on that side sees the slope up to the bed
    assert low[0, 11, 15] < high[0, 11, 15] - 0.002
    flat = (slice(None), slice(0, 5), slice(None))
    assert np.allclose(low[flat], high[flat], atol=FLAT_TOL)


@pytest.mark.parametrize("fill", list(Fill))
def test_tool_occlusion_leaves_the_hidden_cells_to_the_fill_rule(fill):
    heights = np.full((1, *SAND.grid_shape), SAND.h0)
    tool_pos = np.array([[0.16, 0.16, SAND.h0]])  # resting on the sand in the middle
    robot = Occluders.tool(tool_pos, TOOL_SIZE, TOOL_HEIGHT)
    marker = 0.01  # a constant fill no sand cell has
    result = reconstruct(heights, robot, fill=fill, fill_value=marker)
    hidden = hidden_fraction(CAMERA, robot.boxes[0, 0])
    footprint = np.zeros(SAND.grid_shape, dtype=bool)
    footprint[15:17, 15:17] = True
    observed = result.observed[0]
    assert not observed[footprint].any()
    assert not observed[hidden == 1.0].any()  # wholly behind the tool: no point
    assert observed[(hidden < 0.5) & ~footprint].all()  # mostly in view: seen
    # the tool's own points are not sand: every observed cell reads the bed
    assert np.abs(result.heights[0][observed] - SAND.h0).max() < FLAT_TOL
    empty = result.heights[0][~observed]
    assert (~observed).sum() > 4  # the shadow reaches past the footprint
    expected = marker if fill is Fill.CONSTANT else SAND.h0  # flat bed all round the hole
    assert np.abs(empty - expected).max() < 1e-6


def test_nearest_and_interpolated_fill_on_a_slope():
    # a plane tilted in x: nearest copies a neighbour, the harmonic fill recovers the plane
    x = (np.arange(SAND.grid_shape[1]) + 0.5) * SAND.cell_size
    plane = SAND.h0 - 0.02 + 0.1 * x[None, None, :] * np.ones((1, SAND.grid_shape[0], 1))
    robot = Occluders.tool(np.array([[0.16, 0.16, plane[0, 16, 16]]]), TOOL_SIZE, TOOL_HEIGHT)
    near = reconstruct(plane, robot, fill=Fill.NEAREST)
    smooth = reconstruct(plane, robot, fill=Fill.INTERPOLATE)
    empty = ~near.observed[0]
    assert empty.sum() > 4
    err_near = np.abs(near.heights[0] - plane[0])[empty]
    err_smooth = np.abs(smooth.heights[0] - plane[0])[empty]
    assert err_near.max() >= 0.5 * 0.1 * SAND.cell_size  # off by about a cell's rise
    assert err_smooth.max() < 0.25 * err_near.max()


def test_a_capsule_occludes_and_its_points_are_dropped():
    heights = np.full((1, *SAND.grid_shape), SAND.h0)
    # an arm link lying 3 cm above the sand across the box
    caps = np.array([[[0.05, 0.12, SAND.h0 + 0.03, 0.27, 0.12, SAND.h0 + 0.03, 0.015]]])
    robot = Occluders(np.zeros((1, 0, 6)), caps)
    depth = RENDERER.render(heights, robot)
    plain = RENDERER.render(heights)
    assert np.nanmax(plain - depth) > 0.01  # nearer than the sand where the link is
    result = Reconstructor(RENDERER.camera, SAND, fill_value=0.0)(depth, robot)
    hidden = ~result.observed[0]
    assert hidden[10, 10:22].all()  # right under the link, on the side away from the camera
    assert np.abs(result.heights[0][~hidden] - SAND.h0).max() < FLAT_TOL


def test_window_rendering_gives_the_full_image_s_height_map():
    heights = pit(0.02)
    robot = Occluders.tool(np.array([[0.12, 0.14, SAND.h0 - 0.01]]), TOOL_SIZE, TOOL_HEIGHT)
    full = DepthRenderer(CAMERA, SAND, window=False)
    a = Reconstructor(CAMERA, SAND)(full.render(heights, robot), robot)
    b = reconstruct(heights, robot)
    assert np.array_equal(a.counts, b.counts)
    assert np.allclose(a.heights, b.heights, atol=1e-12)


def test_matches_mujoco_ray_casting_on_an_hfield():
    mujoco = pytest.importorskip("mujoco")
    rng = np.random.default_rng(3)
    heights = SAND.h0 + 0.01 * rng.random((1, *SAND.grid_shape))
    field = np.pad(heights[0], 1, mode="edge")
    top, c = field.max(), SAND.cell_size
    rows, cols = field.shape
    xml = (
        f'<mujoco><asset><hfield name="sand" nrow="{rows}" ncol="{cols}" '
        f'size="{(cols - 1) * c / 2} {(rows - 1) * c / 2} {top} 0.01"/></asset><worldbody>'
        f'<geom type="hfield" hfield="sand" pos="{(cols - 2) * c / 2} {(rows - 2) * c / 2} 0"/>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    model.hfield_data[:] = (field / top).ravel()
    mujoco.mj_forward(model, data)
    renderer = DepthRenderer(CAMERA, SAND, window=False)
    dirs = renderer.camera.world_rays()
    geom = np.zeros(dirs.shape[0], np.int32)
    dist = np.zeros(dirs.shape[0])
    origin = renderer.camera.pose.position
    mujoco.mj_multiRay(model, data, origin, dirs.ravel(), None, 1, -1, geom, dist, None,
                       dirs.shape[0], 10.0)  # fmt: skip
    ours = renderer.render(heights)[0].reshape(-1)
    hits = origin + dist[:, None] * dirs
    in_box = (geom >= 0) & np.all((hits[:, :2] >= 0) & (hits[:, :2] < 0.32), axis=1)
    in_box &= (dist >= CAMERA.near) & (dist <= CAMERA.far)
    assert in_box.sum() > 10_000
    assert np.isfinite(ours[in_box]).all()
    assert np.abs(ours[in_box] - dist[in_box]).max() < 1e-6  # the same surface


def test_the_edge_filter_drops_flying_pixels_at_the_tool_silhouette():
    heights = np.full((1, *SAND.grid_shape), SAND.h0)
    robot = Occluders.tool(np.array([[0.16, 0.16, SAND.h0 - 0.01]]), TOOL_SIZE, TOOL_HEIGHT)
    flying = NoiseConfig(depth_sigma_coeff=0.0, dropout=0.0, flying_prob=1.0)
    seeds = np.array([5], np.uint64)
    depth = apply_depth_noise(RENDERER.render(heights, robot), flying, seeds, seeds * 0)
    raw = Reconstructor(RENDERER.camera, SAND, edge_filter=None)(depth, robot)
    kept = Reconstructor(RENDERER.camera, SAND)(depth, robot)
    assert raw.heights.max() > SAND.h0 + 0.005  # sand in mid-air behind the tool's edges
    assert kept.heights.max() < SAND.h0 + 1e-6
