"""sandshape.atomic: whole-or-absent writes and the checks of output paths before the work."""

from __future__ import annotations

import errno
import json
import os

import numpy as np
import pytest

from sandshape import atomic
from sandshape.atomic import (
    Output,
    atomic_write,
    prepare_outputs,
    save_figure,
    write_text_atomic,
)
from sandshape.errors import OutputError
from sandshape.goals import generate_goal_set, load_goal_set, save_goal_set
from sandshape.viz import new_figure


def _no_temp_files(folder) -> bool:
    return not [p for p in os.listdir(folder) if p.endswith(".tmp")]


def test_failure_mid_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "a.json"
    target.write_text('{"old": true}\n')
    full = pytest.raises(OutputError, match="No space left on device.*unchanged")
    with full, atomic_write(target, "w") as handle:
        handle.write('{"new": ')
        raise OSError(errno.ENOSPC, "No space left on device")
    assert json.loads(target.read_text()) == {"old": True}
    assert _no_temp_files(tmp_path)


def test_interrupt_mid_write_keeps_the_old_file(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt), atomic_write(target, "w") as handle:
        handle.write("half")
        raise KeyboardInterrupt
    assert target.read_text() == "old\n" and _no_temp_files(tmp_path)


def test_goal_set_survives_a_full_disk_part_way(tmp_path, monkeypatch):
    """`goals generate --out set.npz` over a good set: a failing member write leaves it whole."""
    good = generate_goal_set("rectangle", 3, seed=1)
    path = save_goal_set(good, tmp_path / "set.npz")
    before = path.read_bytes()
    calls = {"n": 0}
    original = np.lib.format.write_array

    def failing(handle, array, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:  # some members are written, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")
        return original(handle, array, **kwargs)

    monkeypatch.setattr(np.lib.format, "write_array", failing)
    with pytest.raises(OutputError, match="No space left"):
        save_goal_set(generate_goal_set("l", 2, seed=2), path)
    assert path.read_bytes() == before and _no_temp_files(tmp_path)
    monkeypatch.undo()
    np.testing.assert_array_equal(load_goal_set(path).heights, good.heights)


def test_failing_rename_keeps_old_file(tmp_path, monkeypatch):
    target = tmp_path / "x.txt"
    target.write_text("old")

    def no_rename(*args):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(atomic.os, "replace", no_rename)
    with pytest.raises(OutputError, match="Input/output error"):
        write_text_atomic(target, "new")
    assert target.read_text() == "old" and _no_temp_files(tmp_path)


def test_permissions_follow_the_umask_or_the_old_file(tmp_path):
    fresh = write_text_atomic(tmp_path / "new.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert fresh.stat().st_mode & 0o777 == 0o666 & ~mask
    old = tmp_path / "old.txt"
    old.write_text("x")
    old.chmod(0o640)
    assert write_text_atomic(old, "y").stat().st_mode & 0o777 == 0o640


def test_symlinked_output_replaces_the_target_and_reports_it(tmp_path):
    (tmp_path / "real.txt").write_text("old")
    (tmp_path / "link.txt").symlink_to(tmp_path / "real.txt")
    written = write_text_atomic(tmp_path / "link.txt", "new")
    assert written == (tmp_path / "real.txt").resolve()
    assert (tmp_path / "link.txt").is_symlink() and (tmp_path / "real.txt").read_text() == "new"


@pytest.mark.parametrize("suffix", [".png", ".pdf", ".svg"])
def test_figure_in_the_format_its_suffix_names(tmp_path, suffix):
    figure = new_figure((2.0, 2.0))
    figure.add_subplot().plot([0, 1], [0, 1])
    head = save_figure(figure, tmp_path / f"f{suffix}").read_bytes()[:64]
    magic = {".png": b"\x89PNG", ".pdf": b"%PDF", ".svg": b"<?xml"}[suffix]
    assert head.startswith(magic)


@pytest.mark.parametrize("name", ["gallery", "plot.txt", "plot.npz"])
def test_figure_suffix_that_names_no_format_is_refused(tmp_path, name):
    with pytest.raises(OutputError, match="a figure needs one of"):
        prepare_outputs([Output("--plot", tmp_path / name, kind="figure")])


def test_output_that_is_an_input_or_another_output(tmp_path):
    goal = tmp_path / "g.npy"
    goal.write_bytes(b"x")
    (tmp_path / "alias.npy").symlink_to(goal)
    with pytest.raises(OutputError, match="overwrite the input GOAL"):
        prepare_outputs([Output("--out", tmp_path / "alias.npy")], {"GOAL": goal})
    with pytest.raises(OutputError, match="same file"):
        prepare_outputs([Output("--json", tmp_path / "s.out"), Output("--csv", tmp_path / "s.out")])
    plots = Output("--plots", tmp_path / "p", kind="folder", members=("metrics.png",))
    with pytest.raises(OutputError, match="same file"):
        prepare_outputs([Output("--json", tmp_path / "p" / "metrics.png"), plots])
    assert prepare_outputs([Output("--json", tmp_path / "p" / "other.json"), plots])


def test_bad_locations_are_named_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder").mkdir()
    cases = [
        (Output("--json", tmp_path / "file" / "sub" / "a.json"), "is a regular file"),
        (Output("--json", tmp_path / "folder"), "is a folder, not a file"),
        (Output("--plots", tmp_path / "file", kind="folder"), "is a file, not a folder"),
    ]
    for spec, match in cases:
        with pytest.raises(OutputError, match=match):
            prepare_outputs([spec])
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        with pytest.raises(OutputError, match="not writable"):
            prepare_outputs([Output("--json", locked / "a.json")])


def test_missing_folders_are_created_at_write_time_only(tmp_path):
    target = tmp_path / "new" / "deeper" / "a.json"
    resolved = prepare_outputs([Output("--json", target)])
    assert not (tmp_path / "new").exists()
    assert atomic.created_folders([resolved["--json"]]) == [tmp_path / "new", target.parent]
    write_text_atomic(resolved["--json"], "{}")
    assert target.read_text() == "{}"
