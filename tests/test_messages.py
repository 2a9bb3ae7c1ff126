"""What users read: paths and units in square brackets printed as they are (rich would take
``[b]`` or ``[red]`` for markup), and MuJoCo's warnings as one ``warning:`` line."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from sandshape.cli import app

runner = CliRunner()


def test_mujoco_warnings_become_one_python_warning():
    import mujoco

    import sandshape.robot.arm  # noqa: F401  (installs the handler)

    xml = (
        "<mujoco><worldbody><body><joint type='hinge'/><geom size='.1' mass='1'/></body>"
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qvel[:] = 1e300
    with pytest.warns(RuntimeWarning, match=r"^MuJoCo: Nan, Inf or huge value in QVEL") as seen:
        mujoco.mj_step(model, data)
    assert all("\n" not in str(w.message) for w in seen)


def test_execute_prints_bracketed_paths_as_they_are(tmp_path):
    from sandshape.goals import generate_goal
    from sandshape.planners import plan_bcpp
    from sandshape.robot.trajectory import export_plan
    from sandshape.sim import SandConfig

    goal = generate_goal("rectangle", np.random.default_rng(3))
    start = np.array([0.16, 0.16, 0.08])
    plan = plan_bcpp(goal.heights, goal.mask(), start, SandConfig())
    folder = tmp_path / "[b]bold"
    folder.mkdir()
    export_plan(start, plan.waypoints, folder / "[red]t.csv")
    out = tmp_path / "[mm]" / "[red]report.json"
    result = runner.invoke(
        app, ["execute", str(folder / "[red]t.csv"), "--dry-run", "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert out.is_file()
    assert f"report written to {out}" in result.output
    assert "[red]t.csv" in result.output  # the table's title
    assert f"created folder {tmp_path / '[mm]'}" in result.output
