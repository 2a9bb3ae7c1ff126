"""``sandshape plan``: a B-CPP coverage plan for one goal, optionally simulated."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from sandshape.atomic import write_text_atomic
from sandshape.commands import goal_box_configs, report_created, user_errors
from sandshape.errors import ConfigError
from sandshape.goals.goal import GoalSet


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


def check_start(point, env) -> None:
    """A start must lie in the workspace, not below the flat sand surface (ConfigError)."""
    high = env.workspace_high
    inside = all(0.0 <= v <= hi for v, hi in zip(point, high, strict=True))
    if not inside or point[2] < env.sand.h0:
        x, y, z = point
        raise ConfigError(
            f"--start {x:g},{y:g},{z:g} lies outside the workspace: x in [0, {high[0]:g}], "
            f"y in [0, {high[1]:g}], z in [{env.sand.h0:g} (the sand surface), {high[2]:g}] m"
        )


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
        help="B-CPP with options, e.g. bcpp:tool_depth=lowest,overshoot=1.",
    ),
) -> None:
    """Plan B-CPP for a goal: regions, waypoints, path length and expected steps."""
    import numpy as np
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from sandshape.atomic import Output, created_folders, prepare_outputs
    from sandshape.evaluate.methods import MethodSpec, make_strategy
    from sandshape.goals import load_goal
    from sandshape.planners import plan_bcpp

    spec = MethodSpec.parse(method)
    if spec.name != "bcpp":
        raise ConfigError(
            f"plan makes B-CPP plans: --method must be bcpp[:options], got {method!r}"
        )
    strategy = make_strategy(spec)
    point = parse_point(start) if start else None
    paths = prepare_outputs(
        [Output("--out", out), Output("--plot", plot, kind="figure")], {"GOAL": goal}
    )
    new_folders = created_folders([paths["--out"], paths.get("--plot")])
    target = load_goal(goal, index=index)
    sand, env = goal_box_configs(goal, GoalSet.from_goals([target]))
    box_x, box_y = sand.box_size
    if point is not None:
        check_start(point, env)
    # One validated start for the plan and for --simulate alike.
    origin = np.array(point or (box_x / 2, box_y / 2, sand.h0 + env.start_clearance))
    coverage = plan_bcpp(target.heights, target.mask(), origin, sand, strategy.config)
    console = Console()
    table = Table(title=escape(f"B-CPP plan for {goal.name} ({target.family})"))
    for column in ("region", "centroid x, y [cm]", "goal cells", "B-cells", "waypoints"):
        table.add_column(escape(column), justify="right")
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
    text = json.dumps({**coverage.to_dict(), "expected_steps": steps}, indent=1) + "\n"
    console.print(f"waypoints written to {write_text_atomic(paths['--out'], text)}", markup=False)
    if simulate:
        _simulate(target, env, origin, paths.get("--plot"), console, strategy)
    elif plot:
        from sandshape.viz import plot_plan

        written = plot_plan(target.heights, coverage.waypoints, origin, sand, paths["--plot"])
        console.print(f"plan plot written to {written}", markup=False)
    report_created(new_folders)


def _simulate(target, env, origin, plot, console, strategy) -> None:
    import numpy as np

    from sandshape.evaluate.harness import episode_metrics, rollout
    from sandshape.planners.base import EpisodeBatch

    batch = EpisodeBatch(
        target.heights[None], target.mask()[None], origin[None], env, (np.random.default_rng(0),)
    )
    result = rollout(strategy, batch)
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
        written = plot_height_maps(
            [initial, final, target.heights, final - target.heights],
            ["before", "after B-CPP", "goal", "after − goal"],
            plot,
            config=env.sand,
        )
        console.print(f"before/after/goal plot written to {written}", markup=False)
