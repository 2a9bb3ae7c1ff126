"""``sandshape plan``: a B-CPP coverage plan for one goal, optionally simulated; or an MPC run."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from sandshape.commands import user_errors
from sandshape.errors import ConfigError


def parse_point(text: str) -> tuple[float, float, float]:
    """``"X,Y,Z"`` in metres to a tuple; ConfigError on anything else."""
    parts = text.split(",")
    try:
        point = tuple(float(part) for part in parts)
    except ValueError:
        point = ()
    if len(point) != 3 or not all(abs(v) < 10 for v in point):
        raise ConfigError(f"--start must be X,Y,Z in metres (box frame), got {text!r}")
    return point  # type: ignore[return-value]


@user_errors
def plan(
    goal: Path = typer.Argument(
        ..., help="Goal file: .npz (goal or set), .npy, or the paper's .txt."
    ),
    index: int = typer.Option(None, "--index", help="Goal index within a goal set file."),
    start: str = typer.Option(
        None,
        "--start",
        help="End-effector start X,Y,Z [m, box frame]; default above the box centre.",
    ),
    out: Path = typer.Option(
        Path("plan.json"), "--out", help="Where to write the waypoints (JSON)."
    ),
    simulate: bool = typer.Option(False, "--simulate", help="Run the plan in the environment."),
    plot: Path = typer.Option(
        None,
        "--plot",
        help="PNG of goal, result and difference (with --simulate) or of the planned path.",
    ),
    method: str = typer.Option(
        "bcpp",
        "--method",
        help="bcpp (plan offline) or mpc (plans on the sand as it goes; needs --simulate).",
    ),
) -> None:
    """Plan B-CPP for a goal: regions, waypoints, path length and expected steps."""
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from sandshape.env.config import EnvConfig
    from sandshape.goals import load_goal
    from sandshape.planners import plan_bcpp
    from sandshape.sim.config import SandConfig

    if method not in ("bcpp", "mpc"):
        raise ConfigError(f"--method must be bcpp or mpc, got {method!r}")
    if method == "mpc" and not simulate:
        raise ConfigError("method mpc plans on the sand as it goes: add --simulate")
    target = load_goal(goal, index=index)
    sand = SandConfig(grid_shape=target.heights.shape, cell_size=target.cell_size, h0=target.h0)
    env = EnvConfig(sand=sand)
    box_x, box_y = sand.box_size
    origin = np.array(
        parse_point(start) if start else (box_x / 2, box_y / 2, sand.h0 + env.start_clearance)
    )
    if method == "mpc":
        _simulate_mpc(target, env, origin, out, plot, Console())
        return
    coverage = plan_bcpp(target.heights, target.mask(), origin, sand)
    console = Console()
    table = Table(title=f"B-CPP plan for {goal.name} ({target.family})")
    for column in ("region", "centroid x, y [cm]", "goal cells", "B-cells", "waypoints"):
        table.add_column(column, justify="right")
    for region in coverage.regions:
        cx, cy = (100 * v for v in region.centroid)
        table.add_row(
            str(region.label),
            f"{cx:.1f}, {cy:.1f}",
            str(region.n_cells),
            str(region.n_boustrophedon_cells),
            str(region.n_waypoints),
        )
    console.print(table)
    steps = coverage.expected_steps(env.max_delta)
    console.print(
        f"{len(coverage.regions)} regions, {len(coverage.waypoints)} waypoints, "
        f"path {coverage.path_length:.3f} m, expected {steps} steps"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**coverage.to_dict(), "expected_steps": steps}, indent=1) + "\n")
    console.print(f"waypoints written to {out}")
    if simulate:
        _simulate(target, env, origin, plot, console)
    elif plot:
        from sandshape.viz import plot_plan

        plot_plan(target.heights, coverage.waypoints, origin, sand, plot)
        console.print(f"plan plot written to {plot}")


def _simulate(target, env, origin, plot, console) -> None:
    import numpy as np

    from sandshape.evaluate.harness import episode_metrics, rollout
    from sandshape.planners import BcppStrategy
    from sandshape.planners.base import EpisodeBatch

    batch = EpisodeBatch(
        target.heights[None], target.mask()[None], origin[None], env, (np.random.default_rng(0),)
    )
    result = rollout(BcppStrategy(), batch)
    values = episode_metrics(batch, result)
    console.print(
        f"simulated: Height Diff {values['height_diff_mm'][0]:.2f} mm, "
        f"Changed {values['changed_pct'][0]:.1f} %, "
        f"Execution {values['execution_steps'][0]} steps"
    )
    if plot:
        from sandshape.viz import plot_height_maps

        initial = np.full_like(target.heights, env.sand.h0)
        final = result.final[0]
        plot_height_maps(
            [initial, final, target.heights, final - target.heights],
            ["before", "after B-CPP", "goal", "after − goal"],
            plot,
            config=env.sand,
        )
        console.print(f"before/after/goal plot written to {plot}")


def _simulate_mpc(target, env, origin, out, plot, console) -> None:
    """Run MPC on the goal, write the executed path (JSON) and plot it over the final heights."""
    import numpy as np

    from sandshape.evaluate.harness import episode_metrics, rollout
    from sandshape.planners.base import EpisodeBatch
    from sandshape.planners.mpc import MpcStrategy

    batch = EpisodeBatch(
        target.heights[None], target.mask()[None], origin[None], env, (np.random.default_rng(0),)
    )
    strategy = MpcStrategy()
    result = rollout(strategy, batch)
    values = episode_metrics(batch, result)
    path = np.stack(strategy.trace)[:, 0]
    executed = int(values["execution_steps"][0])
    console.print(
        f"MPC: Height Diff {values['height_diff_mm'][0]:.2f} mm, "
        f"Changed {values['changed_pct'][0]:.1f} %, Execution {executed} steps"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    record = {
        "frame": "box corner, x = columns, y = rows, z above the floor",
        "units": "m",
        "method": "mpc",
        "start": origin.tolist(),
        "executed_path": path[: executed + 1].tolist(),
        "execution_steps": executed,
    }
    out.write_text(json.dumps(record, indent=1) + "\n")
    console.print(f"executed path written to {out}")
    if plot:
        from sandshape.viz import plot_plan

        title = "executed MPC path over the final heights"
        plot_plan(result.final[0], path[1 : executed + 1], origin, env.sand, plot, title=title)
        console.print(f"path plot written to {plot}")
