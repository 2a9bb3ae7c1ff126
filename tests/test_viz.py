"""sandshape.viz: PNGs of height maps are written, non-empty and of the requested size."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from sandshape.errors import ConfigError
from sandshape.sim import SandConfig
from sandshape.viz import (
    new_figure,
    outline_segments,
    plot_cross_section,
    plot_height_map,
    plot_height_maps,
    plot_plan,
    save_height_map_png,
)

CONFIG = SandConfig()


def bumpy(seed: int = 0) -> np.ndarray:
    return CONFIG.h0 + np.random.default_rng(seed).uniform(-0.01, 0.01, CONFIG.grid_shape)


def test_save_height_map_png_writes_a_png_of_the_requested_size(tmp_path):
    mask = np.zeros(CONFIG.grid_shape, dtype=bool)
    mask[10:12, 20:22] = True
    path = save_height_map_png(
        tmp_path / "sub" / "map.png", bumpy(), CONFIG, mask, "title", figsize=(6, 4), dpi=50
    )
    assert path.exists() and path.stat().st_size > 1000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imread(path)
    assert image.shape[:2] == (200, 300)
    assert image[..., :3].std() > 0.05  # something was drawn, not a blank canvas


def test_plot_height_map_axes_in_cm_and_colour_range_in_mm():
    ax = plot_height_map(bumpy(), config=CONFIG, vmin=50, vmax=70, title="t")
    image = ax.get_images()[0]
    assert image.get_extent() == [0.0, 32.0, 0.0, 32.0]  # cm, cell edges
    assert image.get_clim() == (50, 70)
    assert np.isclose(image.get_array().mean(), 60.0, atol=0.5)  # mm
    assert ax.get_xlabel() == "x [cm]" and ax.get_title() == "t"


def test_signed_maps_get_a_symmetric_scale():
    diff = np.zeros(CONFIG.grid_shape)
    diff[3, 3] = -0.004
    diff[4, 4] = 0.002
    low, high = plot_height_map(diff).get_images()[0].get_clim()
    assert low == -4.0 and high == 4.0


def test_outline_of_a_two_by_two_footprint_is_its_square():
    mask = np.zeros((5, 5), dtype=bool)
    mask[1:3, 2:4] = True
    segments = outline_segments(mask, 1.0)
    assert len(segments) == 8  # 2 unit edges per side
    assert segments[..., 0].min() == 2 and segments[..., 0].max() == 4
    assert segments[..., 1].min() == 1 and segments[..., 1].max() == 3


def test_plot_height_maps_side_by_side(tmp_path):
    maps = [bumpy(0), bumpy(1), bumpy(0) - bumpy(1)]
    path = plot_height_maps(maps, ["a", "b", "a - b"], tmp_path / "maps.png", CONFIG,
                            shared_scale=True, panel_size=(3, 2), dpi=50)  # fmt: skip
    assert imread(path).shape[:2] == (100, 450)
    with pytest.raises(ConfigError):
        plot_height_maps(maps, ["only one"], tmp_path / "bad.png")


def test_cross_section_and_plan(tmp_path):
    ax = new_figure((4, 3)).add_subplot()
    plot_cross_section(ax, [bumpy()], CONFIG, row=5, labels=["x"], tool=(0.1, 0.05, 0.02))
    assert len(ax.lines) >= 2
    waypoints = np.array([[0.1, 0.1, 0.05], [0.2, 0.1, 0.05], [0.2, 0.2, 0.05]])
    path = plot_plan(bumpy(), waypoints, np.array([0.16, 0.16, 0.08]), CONFIG, tmp_path / "p.png")
    assert path.stat().st_size > 1000


def test_rejects_non_2d_maps(tmp_path):
    with pytest.raises(ConfigError):
        save_height_map_png(tmp_path / "x.png", np.zeros((2, 3, 4)))


@pytest.mark.slow
def test_every_plot_has_one_origin(monkeypatch, tmp_path):
    """Gallery, episode and plan plots all put row 0 at the bottom (y up), no pyplot state."""
    from sandshape import viz
    from sandshape.goals import generate_goal_set
    from sandshape.goals.preview import save_gallery

    figures = []
    real_save = viz.save_figure

    def capture(figure, path, dpi=100):
        figures.append(figure)
        return real_save(figure, path, dpi)

    monkeypatch.setattr(viz, "save_figure", capture)
    goals = generate_goal_set("rectangle", 2, seed=0)
    save_gallery(goals, tmp_path / "gallery.png")
    viz.plot_episode_maps(
        [("bcpp", goals.heights[0], goals.heights[1])], "ep", tmp_path / "e.png", CONFIG
    )
    viz.plot_plan(goals.heights[0], np.zeros((2, 3)), np.zeros(3), CONFIG, tmp_path / "p.png")
    images = [image for figure in figures for ax in figure.axes for image in ax.images]
    assert len(figures) == 3 and len(images) >= 6
    assert {image.origin for image in images} == {"lower"}
    assert all(image.get_extent()[2] == 0.0 for image in images)  # y from 0 (bottom) up


def test_the_library_never_switches_the_matplotlib_backend():
    """A notebook user's backend stays theirs: no matplotlib.use, no pyplot in sandshape."""
    import pathlib

    import sandshape

    root = pathlib.Path(sandshape.__file__).parent
    for path in root.rglob("*.py"):
        text = path.read_text()
        assert "matplotlib.use(" not in text, path
        assert "import matplotlib.pyplot" not in text, path
