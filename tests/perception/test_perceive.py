"""``sandshape perceive``: a rendered depth image round-trips to the source's heights; bad
inputs give one clear line."""

from __future__ import annotations

import json

import numpy as np
import pytest
from perception_helpers import SAND, pit
from typer.testing import CliRunner

from sandshape.cli import app
from sandshape.perception import Camera, DepthRenderer, Occluders, Reconstructor
from sandshape.perception.io import write_depth_png

CAMERA = Camera.default(SAND)
RUNNER = CliRunner()
TOOL = f"0.10,0.12,{SAND.h0 - 0.008}"  # the tool of ``scene``, bottom centre [m]


def write_calibration(tmp_path, camera=CAMERA):
    k = camera.intrinsics
    intr = tmp_path / "intrinsics.json"
    intr.write_text(json.dumps({"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy,
                                "cx": k.cx, "cy": k.cy}))  # fmt: skip
    extr = tmp_path / "extrinsics.json"
    extr.write_text(json.dumps({"position": camera.pose.position.tolist(),
                                "rotation": camera.pose.rotation.tolist()}))  # fmt: skip
    return intr, extr


@pytest.fixture(scope="module")
def scene():
    """A pit with the tool standing in it: full depth image and the source's heights."""
    heights = pit(0.015)
    robot = Occluders.tool(np.array([[0.10, 0.12, SAND.h0 - 0.008]]), (0.02, 0.02), 0.15)
    depth = DepthRenderer(CAMERA, SAND, window=False).render(heights, robot)[0]
    window = DepthRenderer(CAMERA, SAND)  # as ReconstructedHeights renders
    expected = Reconstructor(window.camera, SAND)(window.render(heights, robot), robot)
    return depth, expected


def perceive(tmp_path, depth_file, intr, extr, *extra):
    out = tmp_path / "heights.npy"
    args = ["perceive", str(depth_file), "--intrinsics", str(intr), "--extrinsics", str(extr),
            "--out", str(out), *extra]  # fmt: skip
    return RUNNER.invoke(app, args), out


def test_npy_depth_round_trips_to_the_source_heights(tmp_path, scene):
    depth, expected = scene
    np.save(tmp_path / "depth.npy", depth)
    intr, extr = write_calibration(tmp_path)
    result, out = perceive(tmp_path, tmp_path / "depth.npy", intr, extr, "--tool", TOOL)
    assert result.exit_code == 0, result.output
    assert np.allclose(np.load(out), expected.heights[0], atol=1e-12)  # the env's own H^R
    assert "observed" in result.output
    # without the tool's pose its side faces count as sand: heights rise next to it
    result, out = perceive(tmp_path, tmp_path / "depth.npy", intr, extr)
    assert np.abs(np.load(out) - expected.heights[0]).max() > 0.01


def test_png_in_mm_and_ros_yaml_match_the_npy(tmp_path, scene):
    depth, _ = scene
    np.save(tmp_path / "depth.npy", depth)
    write_depth_png(tmp_path / "depth.png", depth)
    intr, extr = write_calibration(tmp_path)
    k = CAMERA.intrinsics
    yaml_file = tmp_path / "camera.yaml"
    yaml_file.write_text(
        f"image_width: {k.width}\nimage_height: {k.height}\ncamera_name: zed\n"
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{k.fx}, 0, {k.cx}, 0, {k.fy}, {k.cy}, "
        "0, 0, 1]\ndistortion_model: plumb_bob\n"
    )
    ok_npy, out_npy = perceive(tmp_path, tmp_path / "depth.npy", intr, extr, "--tool", TOOL)
    ref = np.load(out_npy)
    plot = str(tmp_path / "p.png")
    ok_png, out_png = perceive(
        tmp_path, tmp_path / "depth.png", yaml_file, extr, "--plot", plot, "--tool", TOOL
    )
    assert ok_npy.exit_code == 0 and ok_png.exit_code == 0, ok_png.output
    # mm quantisation: a depth step of 0.5 mm moves a point by under 0.5 mm vertically
    assert np.abs(np.load(out_png) - ref).max() < 5e-4
    assert (tmp_path / "p.png").stat().st_size > 0


def test_round_trip_without_the_tool_is_exact(tmp_path):
    heights = pit(0.02)
    depth = DepthRenderer(CAMERA, SAND, window=False).render(heights)[0]
    np.save(tmp_path / "depth.npy", depth)
    intr, extr = write_calibration(tmp_path)
    result, out = perceive(tmp_path, tmp_path / "depth.npy", intr, extr)
    assert result.exit_code == 0, result.output
    window = DepthRenderer(CAMERA, SAND)
    expected = Reconstructor(window.camera, SAND)(window.render(heights)).heights[0]
    assert np.allclose(np.load(out), expected, atol=1e-12)


def one_error_line(result):
    assert result.exit_code == 1
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    return lines[0]


def test_bad_inputs_give_one_clear_line(tmp_path, scene):
    depth, _ = scene
    intr, extr = write_calibration(tmp_path)
    np.save(tmp_path / "depth.npy", depth)
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "rgb.png", np.zeros((4, 5, 3), dtype=np.uint8))
    line = one_error_line(perceive(tmp_path, tmp_path / "rgb.png", intr, extr)[0])
    assert "16-bit" in line
    (tmp_path / "broken.png").write_bytes(b"not a png")
    assert "cannot read" in one_error_line(
        perceive(tmp_path, tmp_path / "broken.png", intr, extr)[0]
    )
    np.save(tmp_path / "small.npy", depth[:-2])
    line = one_error_line(perceive(tmp_path, tmp_path / "small.npy", intr, extr)[0])
    assert "intrinsics say" in line
    np.save(tmp_path / "mm.npy", depth * 1000)
    assert "millimetres" in one_error_line(perceive(tmp_path, tmp_path / "mm.npy", intr, extr)[0])
    away = tmp_path / "away.json"
    away.write_text(json.dumps({"position": [0.16, -0.1, 0.43], "look_at": [0.16, -1.0, 0.43]}))
    line = one_error_line(perceive(tmp_path, tmp_path / "depth.npy", intr, away)[0])
    assert "box" in line
    bad_rot = tmp_path / "bad_rot.json"
    bad_rot.write_text(json.dumps({"position": [0, 0, 1], "rotation": [[1, 0, 0], [0, 2, 0],
                                                                     [0, 0, 1]]}))  # fmt: skip
    assert "orthonormal" in one_error_line(
        perceive(tmp_path, tmp_path / "depth.npy", intr, bad_rot)[0]
    )
    (tmp_path / "bad.json").write_text("{width: 3")
    assert "not valid JSON" in one_error_line(
        perceive(tmp_path, tmp_path / "depth.npy", tmp_path / "bad.json", extr)[0]
    )
    no_k = tmp_path / "no_k.json"
    no_k.write_text(json.dumps({"width": 10, "height": 10}))
    assert "no intrinsics" in one_error_line(
        perceive(tmp_path, tmp_path / "depth.npy", no_k, extr)[0]
    )
    missing = tmp_path / "missing.npy"
    assert "no such file" in one_error_line(perceive(tmp_path, missing, intr, extr)[0])


def test_height_map_and_plot_are_written_whole_or_not_at_all(tmp_path, scene, monkeypatch):
    """A full disk leaves the old height map byte for byte (``np.save`` truncated it first), and
    a plot that cannot be written takes the height map with it."""
    from sandshape import atomic

    np.save(tmp_path / "depth.npy", scene[0])
    intr, extr = write_calibration(tmp_path)
    (tmp_path / "heights.npy").write_bytes(b"the old map")

    def full(_fd):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as patch:
        patch.setattr(atomic.os, "fsync", full)
        result, out = perceive(tmp_path, tmp_path / "depth.npy", intr, extr)
    assert result.exit_code == 1 and "No space left" in result.output, result.output
    assert out.read_bytes() == b"the old map"

    def plot_fails(figure, path, **kwargs):
        raise atomic.OutputError(f"cannot write {path}: No space left on device")

    monkeypatch.setattr(atomic, "save_figure", plot_fails)
    result, out = perceive(tmp_path, tmp_path / "depth.npy", intr, extr, "--plot",
                           str(tmp_path / "p.png"))  # fmt: skip
    assert result.exit_code == 1, result.output
    assert out.read_bytes() == b"the old map"
    assert not list(tmp_path.glob(".*.tmp"))
