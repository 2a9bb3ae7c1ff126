"""Damaged, foreign and odd goal files: each is one GoalFileError line, never a traceback."""

from __future__ import annotations

import io
import os
import zipfile

import numpy as np
import pytest
from goal_helpers import pit

from sandshape.errors import GoalFileError
from sandshape.goals import generate_goal_set, load_goal_set, save_goal_set
from sandshape.goals.io import MAX_GOAL_CELLS


@pytest.fixture(scope="module")
def good_set():
    return generate_goal_set("rectangle", 2, seed=3, split="test")


def _members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write_members(path, members: dict[str, bytes], compress=zipfile.ZIP_STORED) -> None:
    with zipfile.ZipFile(path, "w", compression=compress) as archive:
        for name, data in members.items():
            archive.writestr(name, data)


def _npy(value) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.asarray(value), allow_pickle=False)
    return buffer.getvalue()


def _replaced(tmp_path, good_set, **entries) -> os.PathLike:
    source = save_goal_set(good_set, tmp_path / "good.npz")
    members = _members(source)
    for name, value in entries.items():
        members[f"{name}.npy"] = _npy(value)
    path = tmp_path / "bad.npz"
    _write_members(path, members)
    return path


def _one_line_error(path, match: str) -> None:
    with pytest.raises(GoalFileError, match=match) as caught:
        load_goal_set(path)
    assert "\n" not in str(caught.value)


def test_corrupt_npy_header(tmp_path, config):
    raw = bytearray(_npy(pit(config, slice(12, 18), slice(12, 18), 0.01)))
    start = raw.index(b"{")
    raw[start : start + 12] = b"{'descr': '<"  # an unterminated string literal in the header
    raw[start + 12 : start + 14] = b"\n "
    (tmp_path / "bad.npy").write_bytes(bytes(raw))
    _one_line_error(tmp_path / "bad.npy", "bad.npy")


def test_damaged_npz_member(tmp_path, good_set):
    source = save_goal_set(good_set, tmp_path / "good.npz")
    raw = bytearray(source.read_bytes())
    middle = len(raw) // 2
    raw[middle : middle + 64] = bytes(64)  # zeros inside the deflated heights
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    _one_line_error(tmp_path / "bad.npz", "bad.npz")


@pytest.mark.parametrize(
    ("entries", "match"),
    [
        ({"cell_size": np.array([])}, "cell_size"),
        ({"h0": np.array("x")}, "h0"),
        ({"params": np.array("null")}, "params"),
        ({"params": np.array(3.0)}, "params"),
        ({"seeds": np.array([2**63, 1], dtype=np.uint64)}, "2\\*\\*63"),
        ({"format": np.array("someone-elses-goals")}, "format"),
        ({"version": np.array(2)}, "version 2"),
        ({"families": np.array([1, 2])}, "families"),
    ],
)
def test_metadata_of_wrong_type_shape_or_origin(tmp_path, good_set, entries, match):
    _one_line_error(_replaced(tmp_path, good_set, **entries), match)


def test_member_that_is_not_an_array(tmp_path, good_set):
    source = save_goal_set(good_set, tmp_path / "good.npz")
    members = _members(source) | {"notes.txt": b"hello"}
    _write_members(tmp_path / "odd.npz", members)
    _one_line_error(tmp_path / "odd.npz", "not a NumPy array")


def test_bool_npy_is_not_millimetres(tmp_path):
    np.save(tmp_path / "mask.npy", np.ones((32, 32), dtype=bool))
    _one_line_error(tmp_path / "mask.npy", "booleans")


def test_symlink_loop_is_not_not_found(tmp_path):
    (tmp_path / "a.npz").symlink_to(tmp_path / "b.npz")
    (tmp_path / "b.npz").symlink_to(tmp_path / "a.npz")
    _one_line_error(tmp_path / "a.npz", "symlink loop")


def test_huge_grid_is_refused_with_the_limit_and_how_to_lift_it(tmp_path, monkeypatch, config):
    side = int(np.sqrt(MAX_GOAL_CELLS)) + 1
    heights = np.full((side, side), config.h0)
    heights[side // 2 - 3 : side // 2 + 3, side // 2 - 3 : side // 2 + 3] -= 0.005
    path = tmp_path / "big.npz"
    _write_members(
        path,
        {
            "heights.npy": _npy(heights),
            "cell_size.npy": _npy(config.cell_size),
            "h0.npy": _npy(config.h0),
        },
    )
    _one_line_error(path, f"limit of {MAX_GOAL_CELLS} cells.*SANDSHAPE_MAX_GOAL_CELLS")
    monkeypatch.setenv("SANDSHAPE_MAX_GOAL_CELLS", str(side * side))
    assert load_goal_set(path).shape == (side, side)
