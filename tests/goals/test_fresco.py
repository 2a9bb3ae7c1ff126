"""Fragment meshes: orientation, scaling, rasterised imprint, file formats, bad meshes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from sandshape.errors import GoalFileError
from sandshape.goals import fragment_goal_from_mesh, generate_goal_set, make_viable
from sandshape.goals.fresco import lowest_surface
from sandshape.sim import SandConfig

FORMATS = ("obj", "ply", "stl")


def _rotate(mesh: trimesh.Trimesh, angle: float, axis) -> trimesh.Trimesh:
    mesh = mesh.copy()
    mesh.apply_transform(trimesh.transformations.rotation_matrix(angle, axis))
    return mesh


def bumpy_slab(thickness_mm) -> trimesh.Trimesh:
    """A 72 x 46 mm slab, flat face at z = 0, back at z = -thickness(x, y) [mm]."""
    slab = trimesh.creation.box(extents=(72.0, 46.0, 1.0))
    slab.apply_translation((0.0, 0.0, -0.5))
    slab = slab.subdivide_to_size(max_edge=2.0)
    x, y, z = slab.vertices.T
    slab.vertices[:, 2] = z * thickness_mm(x, y)  # z in [-1, 0] -> [-t, 0]
    return slab


def thickness(x, y):
    return 12.0 + 10.0 * np.exp(-(x**2 + y**2) / (2 * 15.0**2))


@pytest.mark.parametrize("fmt", FORMATS)
def test_box_imprint_from_each_format(tmp_path, fmt):
    config = SandConfig()
    box = _rotate(trimesh.creation.box(extents=(65.0, 45.0, 20.0)), np.pi / 2, (1, 0, 0))
    path = tmp_path / f"box.{fmt}"
    box.export(path)
    goal = fragment_goal_from_mesh(path, config)
    assert goal.family == "fresco" and goal.params["orientation"] == "facet"
    # Painted face 5 mm above the sand: a 20 mm box digs 15 mm over its 65 x 45 mm footprint.
    expected = np.full((32, 32), config.h0)
    expected[14:18, 13:19] = config.h0 - 0.015  # centres inside 127.5-192.5 x 137.5-182.5 mm
    np.testing.assert_allclose(goal.heights, make_viable(expected, config), atol=1e-9)
    assert goal.params["raw_depth_mm"] == pytest.approx(15.0)


@pytest.mark.parametrize("fmt", FORMATS)
def test_bumpy_slab_is_turned_painted_face_up(tmp_path, fmt):
    config = SandConfig()
    slab = _rotate(bumpy_slab(thickness), -np.pi / 2, (0, 1, 0))  # painted face now looks -x
    path = tmp_path / f"slab.{fmt}"
    slab.export(path)
    goal = fragment_goal_from_mesh(path, config)
    np.testing.assert_allclose(goal.params["painted_normal"], [-1, 0, 0], atol=1e-6)
    # Reference imprint from the thickness at cell centres, the slab being 72 x 46 mm.
    xs = (np.arange(32) + 0.5) * 10 - 160
    xx, yy = np.meshgrid(xs, xs)
    inside = (np.abs(xx) < 36) & (np.abs(yy) < 23)
    raw = config.h0 - np.where(inside, thickness(xx, yy) - 5.0, 0.0) * 1e-3
    assert goal.params["raw_depth_mm"] == pytest.approx(
        thickness(xx, yy)[inside].max() - 5, abs=0.3
    )
    np.testing.assert_allclose(goal.heights, make_viable(raw, config), atol=3e-4)
    # The user's axis gives the same; the opposite axis puts the bumpy back up.
    by_axis = fragment_goal_from_mesh(path, config, up_axis="-x")
    np.testing.assert_allclose(by_axis.heights, goal.heights, atol=1e-9)
    flipped = fragment_goal_from_mesh(path, config, up_axis="x")
    assert flipped.params["raw_depth_mm"] == pytest.approx(22.0 - 5.0, abs=0.3)  # flat face down
    assert not np.allclose(flipped.heights, goal.heights)


def test_scale_into_range_units_and_too_large(tmp_path):
    config = SandConfig()
    big = trimesh.creation.box(extents=(200.0, 150.0, 20.0))
    big.export(tmp_path / "big.stl")
    goal = fragment_goal_from_mesh(tmp_path / "big.stl", config)
    assert goal.params["scale"] == pytest.approx(0.5)
    assert goal.params["bbox_mm"] == pytest.approx([100.0, 75.0])
    with pytest.raises(GoalFileError, match="200 mm across"):
        fragment_goal_from_mesh(tmp_path / "big.stl", config, scale_to_range=False)
    metres = trimesh.creation.box(extents=(0.065, 0.045, 0.02))
    metres.export(tmp_path / "metres.ply")
    in_m = fragment_goal_from_mesh(tmp_path / "metres.ply", config, unit="m")
    assert in_m.params["scale"] == pytest.approx(1.0)
    assert in_m.mask().sum() == 6 * 4
    with pytest.raises(GoalFileError, match="unit"):
        fragment_goal_from_mesh(tmp_path / "metres.ply", config, unit="inch")
    with pytest.raises(GoalFileError, match="up axis"):
        fragment_goal_from_mesh(tmp_path / "metres.ply", config, up_axis="w")


def test_random_yaw_and_offset_are_seeded(tmp_path):
    slab = bumpy_slab(thickness)
    slab.export(tmp_path / "slab.obj")
    a = fragment_goal_from_mesh(tmp_path / "slab.obj", rng=np.random.default_rng(3))
    b = fragment_goal_from_mesh(tmp_path / "slab.obj", rng=np.random.default_rng(3))
    c = fragment_goal_from_mesh(tmp_path / "slab.obj", rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a.heights, b.heights)
    assert a.params["yaw_rad"] != c.params["yaw_rad"]
    goals = generate_goal_set("fresco", 3, seed=1, meshes=[tmp_path / "slab.obj"])
    assert [p["mesh"] for p in goals.params] == ["slab.obj"] * 3


def test_bad_meshes(tmp_path):
    with pytest.raises(GoalFileError, match="not found"):
        fragment_goal_from_mesh(tmp_path / "none.ply")
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01")
    with pytest.raises(GoalFileError):
        fragment_goal_from_mesh(tmp_path / "junk.ply")
    tiny = trimesh.creation.box(extents=(40.0, 15.0, 20.0))  # scaled to 40 mm: 1.5 cells wide
    with pytest.raises(GoalFileError, match="stroke"):
        fragment_goal_from_mesh(tiny)


def test_lowest_surface_takes_the_bottom_of_a_closed_mesh():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.02))
    box.apply_translation((0.081, 0.081, 0.05))  # spans 56-106 mm, z 40-60 mm
    z = lowest_surface(box.vertices, box.faces, (16, 16), 0.01)
    assert np.isfinite(z).sum() == 25
    np.testing.assert_allclose(z[np.isfinite(z)], 0.04)
