"""``sandshape execute``: replay a joint trajectory on the simulated UR5e over the sand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer

from sandshape.commands import report_created, user_errors
from sandshape.errors import ConfigError


@user_errors
def execute(
    trajectory: Path = typer.Argument(..., help="Joint trajectory CSV (with its .json beside it)."),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="Replay in simulation (MuJoCo arm + sand); required."
    ),
    goal: Path = typer.Option(
        None, "--goal", help="Goal (.npy/.npz) the plan was made for: report the shaping metrics."
    ),
    index: int = typer.Option(None, "--index", help="Goal index within a goal set file."),
    meta: Path = typer.Option(None, "--json", help="Trajectory JSON; default beside the CSV."),
    out: Path = typer.Option(None, "--out", help="Write the replay report here (JSON)."),
    plot: Path = typer.Option(
        None, "--plot", help="PNG of the sand after the replay (and the goal and difference)."
    ),
) -> None:
    """Replay TRAJECTORY on the simulated UR5e: tracking error, waypoints and sand metrics."""
    if not dry_run:
        raise ConfigError(
            "only --dry-run is supported: sandshape does not drive a real arm (see "
            "examples/ur_rtde_servoj.py for streaming the CSV to a UR with ur_rtde)"
        )
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from sandshape.atomic import (
        Output,
        all_or_none,
        created_folders,
        prepare_outputs,
        write_text_atomic,
    )
    from sandshape.robot.replay import replay
    from sandshape.robot.trajectory import read_trajectory
    from sandshape.sim.config import SandConfig

    # Every output is checked, and its folders made, before the replay; inputs are only read.
    paths = prepare_outputs(
        [Output("--out", out, suffixes=(".json",)), Output("--plot", plot, kind="figure")],
        {
            "TRAJECTORY": trajectory,
            "--json": meta if meta is not None else trajectory.with_suffix(".json"),
            "--goal": goal,
        },
    )
    new_folders = created_folders([paths.get("--out"), paths.get("--plot")])
    traj = read_trajectory(trajectory, meta)
    target = None
    sand = SandConfig()
    if goal is not None:
        from sandshape.goals import load_goal

        target = load_goal(goal, index=index)
        sand = SandConfig(grid_shape=target.heights.shape, cell_size=target.cell_size, h0=target.h0)
    result = replay(traj, sand)
    tick = 1.0 / traj.robot.control_rate
    report = {
        "trajectory": str(trajectory),
        "duration_s": traj.duration,
        "samples": len(traj.time),
        "waypoints": len(traj.waypoints),
        "tracking_error_mean_mm": float(result.tracking_error.mean() * 1000),
        "tracking_error_max_mm": float(result.tracking_error.max() * 1000),
        "waypoint_error_max_mm": float(result.waypoint_error.max() * 1000),
        "torque_saturated": result.torque_saturated,
        "joint_limit": result.joint_limit,
    }
    if target is not None:
        from sandshape.evaluate import metrics

        final, mask = result.heights[None], target.mask()[None]
        ticks = int(metrics.execution_steps(result.in_sand[None])[0])
        report.update(
            height_diff_mm=float(metrics.height_diff_mm(target.heights[None], final, mask)[0]),
            changed_pct=float(metrics.changed_percent(final, mask, sand.h0)[0]),
            execution_ticks=ticks,
            execution_s=ticks * tick,
        )
    table = Table(title=escape(f"dry run of {trajectory.name} on the simulated UR5e"))
    table.add_column("quantity")
    table.add_column("value", justify="right")
    rows = [
        ("duration", f"{traj.duration:.2f} s ({len(traj.time)} samples)"),
        ("waypoints", str(len(traj.waypoints))),
        (
            "tool tracking error mean / max",
            f"{report['tracking_error_mean_mm']:.3f} / {report['tracking_error_max_mm']:.3f} mm",
        ),
        ("worst miss of a waypoint", f"{report['waypoint_error_max_mm']:.3f} mm"),
        ("torque saturated / joint limit", f"{result.torque_saturated} / {result.joint_limit}"),
    ]
    if target is not None:
        rows += [
            ("Height Diff", f"{report['height_diff_mm']:.2f} mm"),
            ("Changed", f"{report['changed_pct']:.1f} %"),
            ("Execution", f"{report['execution_ticks']} ticks ({report['execution_s']:.2f} s)"),
        ]
    for name, value in rows:
        table.add_row(name, value)
    console = Console()
    console.print(table)
    with all_or_none():  # the plot and the report, or neither
        if plot is not None:
            from sandshape.viz import plot_height_maps

            maps, titles = [result.heights], ["after the dry run"]
            if target is not None:
                maps += [target.heights, result.heights - target.heights]
                titles += ["goal", "after − goal"]
            plot_height_maps(maps, titles, paths["--plot"], config=sand)
        if out is not None:
            write_text_atomic(paths["--out"], _report_json(report))
    if plot is not None:
        typer.echo(f"height maps written to {paths['--plot']}")  # plain: no markup, no wrap
    if out is not None:
        typer.echo(f"report written to {paths['--out']}")
    report_created(new_folders)


def _report_json(report: dict) -> str:
    """The report as strict JSON: a NaN or infinity (which JSON cannot hold) is an error."""
    bad = [k for k, v in report.items() if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        raise ConfigError(
            f"the replay gave non-finite {', '.join(bad)}; no report written (is the "
            "trajectory finite?)"
        )
    return json.dumps(report, indent=1, allow_nan=False) + "\n"
