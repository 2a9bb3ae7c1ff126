"""Outputs of the newer commands: inputs (policies, depth files, trajectories and their JSON,
through links and siblings) are never overwritten, and outputs are written all or none."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from sandshape import atomic
from sandshape.cli import app
from sandshape.errors import OutputError

runner = CliRunner()


def _refused(result, match: str) -> None:
    assert result.exit_code == 1, result.output
    errors = [ln for ln in result.output.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and match in errors[0], result.output
    assert "Traceback" not in result.output


@pytest.fixture()
def inputs(tmp_path):
    """Stand-ins for every file the commands read: refused outputs are checked before any of
    them is opened, so only their bytes (which must not change) matter."""
    files = {
        "depth": tmp_path / "depth.npy",
        "intr": tmp_path / "intrinsics.json",
        "extr": tmp_path / "extrinsics.json",
        "traj": tmp_path / "t.csv",
        "meta": tmp_path / "t.json",
    }
    np.save(files["depth"], np.full((4, 4), 0.5))
    for key in ("intr", "extr", "traj", "meta"):
        files[key].write_text(f"{key} bytes\n")
    (tmp_path / "lnk.npy").symlink_to(files["intr"])
    (tmp_path / "link.csv").symlink_to(files["traj"])
    (tmp_path / "dlink.npy").symlink_to(files["depth"])
    return files


def _perceive(files, *extra):
    return ["perceive", str(files["depth"]), "--intrinsics", str(files["intr"]),
            "--extrinsics", str(files["extr"]), *extra]  # fmt: skip


def test_perceive_and_execute_never_overwrite_what_they_read(tmp_path, inputs):
    before = {p: p.read_bytes() for p in inputs.values()}
    traj = str(inputs["traj"])
    cases = [
        (_perceive(inputs, "--out", str(inputs["depth"])), "overwrite the input DEPTH"),
        (_perceive(inputs, "--out", str(tmp_path / "dlink.npy")), "overwrite the input DEPTH"),
        (_perceive(inputs, "--out", str(tmp_path / "lnk.npy")), "overwrite the input --intrinsics"),
        (["execute", traj, "--dry-run", "--out", traj], "overwrite the input TRAJECTORY"),
        (["execute", traj, "--dry-run", "--out", str(inputs["meta"])], "overwrite the input"),
        (
            ["execute", str(tmp_path / "link.csv"), "--dry-run", "--out", traj],
            "overwrite the input TRAJECTORY",
        ),
        (
            [
                "execute",
                traj,
                "--dry-run",
                "--out",
                str(tmp_path / "x.png"),
                "--plot",
                str(tmp_path / "x.png"),
            ],  # fmt: skip
            "must end in .json",
        ),
        (
            [
                "execute",
                traj,
                "--dry-run",
                "--out",
                str(tmp_path / "x.json"),
                "--plot",
                str(tmp_path / "x.json"),
            ],  # fmt: skip
            "suffix '.json'",
        ),
    ]
    for command, match in cases:
        _refused(runner.invoke(app, command), match)
    assert {p: p.read_bytes() for p in before} == before
    assert not (tmp_path / "x.json").exists() and not (tmp_path / "x.png").exists()


def test_plan_trajectory_json_is_checked_where_it_is_written(tmp_path, inputs):
    """``link.csv -> t.csv``: the JSON goes beside the real CSV (t.json), so ``--out t.json``
    collides with it (the check looked at link.json)."""
    goal = tmp_path / "g.npy"
    np.save(goal, np.full((32, 32), 0.06))
    command = ["plan", str(goal), "--out", str(inputs["meta"]),
               "--trajectory", str(tmp_path / "link.csv")]  # fmt: skip
    _refused(runner.invoke(app, command), "are the same file")
    assert inputs["meta"].read_text() == "meta bytes\n"


def test_a_policy_file_counts_as_an_input(small_policy):
    policy = small_policy[0]
    before = policy.read_bytes()
    for flag in ("--json", "--csv"):
        command = ["evaluate", "--method", f"bcpp,rl:{policy}", "--episodes", "1",
                   "--no-progress", flag, str(policy)]  # fmt: skip
        _refused(runner.invoke(app, command), "would overwrite the input --method rl:")
    assert policy.read_bytes() == before


def test_outputs_are_all_or_none_and_an_uncreatable_folder_fails_first(tmp_path, small_goals):
    from sandshape.goals import save_goal_set

    goals = save_goal_set(small_goals, tmp_path / "set.npz")
    old = tmp_path / "ok.json"
    command = ["evaluate", "--goals", str(goals), "--episodes", "1", "--no-progress",
               "--json", str(tmp_path / "new" / "r.json"),
               "--csv", "/proc/nope/x.csv"]  # fmt: skip
    _refused(runner.invoke(app, command), "cannot create folder /proc/nope")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set.npz"]  # "new" made, then removed
    old.write_text("old\n")
    with pytest.raises(OutputError), atomic.all_or_none():
        atomic.write_text_atomic(old, "new\n")
        atomic.write_text_atomic(tmp_path / "b.json", "{}")
        raise OutputError("the last output failed")
    assert old.read_text() == "old\n" and not (tmp_path / "b.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    with atomic.all_or_none():
        atomic.write_text_atomic(old, "new\n")
        assert old.read_text() == "old\n"  # staged until the block ends
    assert old.read_text() == "new\n"


def test_train_checks_its_run_folder_before_the_setup(tmp_path):
    blocker = tmp_path / "blocker"
    blocker.write_text("a file")
    cases = [
        (["train", "--out", str(blocker)], "is a file, not a folder"),
        (["train", "--out", str(blocker / "run")], "is a regular file"),
        (["train", "--resume", str(blocker)], "is a file, not a folder"),
    ]
    for command, match in cases:
        _refused(runner.invoke(app, command), match)
    assert blocker.read_text() == "a file"


def test_square_brackets_in_trains_table_and_hint_survive_rich(tmp_path):
    from rich.console import Console

    from sandshape.commands.train import _print_result
    from sandshape.rl.train import TrainResult

    metrics = {"height_diff_mm": 1.0, "changed_pct": 2.0, "execution_steps": 3.0}
    row = {"steps": 10, "updates": 5, "wall_time_s": 6.0, **metrics}
    result = TrainResult(tmp_path / "[b]" / "[red]run", 10, 5, 6.0, [row], metrics)
    console = Console(record=True, width=200)
    _print_result(console, result)
    text = console.export_text()
    for unit in ("[min]", "[mm]", "[%]", "[steps]"):
        assert unit in text, text
    assert f"--resume {tmp_path / '[b]' / '[red]run'}" in text


def test_execute_report_is_strict_json():
    """A NaN (from NaN waypoints) was written as a bare ``NaN``, which is not JSON."""
    import json

    from sandshape.commands.execute import _report_json
    from sandshape.errors import ConfigError

    assert json.loads(_report_json({"samples": 3, "duration_s": 1.5})) == {
        "samples": 3,
        "duration_s": 1.5,
    }
    with pytest.raises(ConfigError, match="non-finite tracking_error_max_mm"):
        _report_json({"samples": 3, "tracking_error_max_mm": float("nan")})
