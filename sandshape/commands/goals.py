"""``sandshape goals generate | show | check``: make, inspect and validate goal files."""

from __future__ import annotations

import time
import warnings
from enum import Enum
from pathlib import Path

import numpy as np
import typer

from sandshape.commands import user_errors

app = typer.Typer(
    help="Goal height maps: generate sets, show them, check a user's goal file.",
    no_args_is_help=True,
)


class GoalType(str, Enum):
    rectangle = "rectangle"
    l = "l"  # noqa: E741 - the family is called "l"
    polygon = "polygon"
    fresco = "fresco"
    all = "all"


class Split(str, Enum):
    train = "train"
    test = "test"


@app.command("generate")
@user_errors
def generate(
    goal_type: GoalType = typer.Option(GoalType.all, "--type", help="Goal family, or all four."),
    count: int = typer.Option(100, "--count", min=1, help="Goals per family."),
    seed: int = typer.Option(0, "--seed", help="Set seed (goal i comes from (seed, family, i))."),
    split: Split = typer.Option(Split.test, "--split", help="Which split's ranges to draw from."),
    mesh: list[Path] = typer.Option(
        None, "--mesh", help="Fragment mesh (OBJ/PLY/STL) for fresco goals; repeat for several."
    ),
    out: Path = typer.Option(None, "--out", help="Output .npz (default: goals_<type>_<split>...)."),
    preview: Path = typer.Option(None, "--preview", help="Also write a PNG gallery here."),
) -> None:
    """Generate a goal set and write it as a byte-reproducible .npz."""
    from sandshape.goals import generate_goal_set

    if out is None:
        out = Path(f"goals_{goal_type.value}_{split.value}_seed{seed}_n{count}.npz")
    if out.suffix.lower() != ".npz":
        from sandshape.errors import ConfigError

        raise ConfigError(f"--out must end in .npz, got {out}")
    start = time.perf_counter()
    goals = generate_goal_set(
        goal_type.value, count, seed, split.value, meshes=mesh or None, progress=True
    )
    elapsed = time.perf_counter() - start
    goals.save(out)
    typer.echo(
        f"wrote {len(goals)} goals to {out} ({out.stat().st_size / 1024:.0f} KiB, "
        f"generated in {elapsed:.1f} s)"
    )
    if preview is not None:
        from sandshape.goals.preview import save_gallery

        typer.echo(f"preview: {save_gallery(goals, preview)}")


def _summary_rows(goals) -> list[tuple[str, ...]]:
    rows = []
    areas, depths = goals.areas * 1e4, goals.depths * 1e3
    for family in dict.fromkeys(goals.families.tolist()):
        sel = goals.families == family
        rows.append(
            (
                family,
                str(int(sel.sum())),
                f"{areas[sel].min():.0f}-{areas[sel].max():.0f}",
                f"{areas[sel].mean():.1f}",
                f"{depths[sel].min():.1f}-{depths[sel].max():.1f}",
                f"{depths[sel].mean():.1f}",
            )
        )
    return rows


@app.command("show")
@user_errors
def show(
    file: Path = typer.Argument(..., help="Goal file (.npz, .npy, .txt/.csv)."),
    out: Path = typer.Option(None, "--out", help="Gallery PNG (default: FILE with .png)."),
) -> None:
    """Print a table of a goal set (count, area, depth per family) and write a PNG gallery."""
    from rich.console import Console
    from rich.table import Table

    from sandshape.goals import load_goal_set
    from sandshape.goals.preview import save_gallery

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        goals = load_goal_set(file)
    table = Table(title=f"{file}: {len(goals)} goals on {goals.shape[0]} x {goals.shape[1]} cells")
    for name in ("family", "count", "area cm²", "mean", "depth mm", "mean"):
        table.add_column(name, justify="left" if name == "family" else "right")
    for row in _summary_rows(goals):
        table.add_row(*row)
    console = Console()
    console.print(table)
    for w in caught:
        typer.echo(f"warning: {w.message}", err=True)
    path = save_gallery(goals, out if out is not None else file.with_suffix(".png"))
    typer.echo(f"gallery: {path}")


@app.command("check")
@user_errors
def check(file: Path = typer.Argument(..., help="Goal file (.npz, .npy, .txt/.csv).")) -> None:
    """Validate a goal file: say what is wrong, or how far each goal is from viable.

    Exit code 0 when every goal passes the goal rules, 1 when the file cannot be used, 2 when
    it loads but some goals break the rules (not viable, too large or deep, one stroke, ...).
    """
    from sandshape.goals import (
        goal_rule_violations,
        load_goal_set,
        sand_config_for,
        viability_report,
    )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        goals = load_goal_set(file)
    config = sand_config_for(goals)
    typer.echo(
        f"{file}: {len(goals)} goal(s) on {goals.shape[0]} x {goals.shape[1]} cells of "
        f"{goals.cell_size * 1e3:g} mm, h0 = {goals.h0 * 1e3:g} mm"
    )
    failing = 0
    for i, heights in enumerate(goals.heights):
        problems = goal_rule_violations(heights, config)
        if problems:
            failing += 1
            if failing <= 20:
                typer.echo(f"goal {i} ({goals.families[i]}): " + "; ".join(problems))
        elif len(goals) == 1:
            typer.echo(viability_report(heights, config).summary())
    if failing > 20:
        typer.echo(f"... and {failing - 20} more")
    if failing:
        typer.echo(f"{failing} of {len(goals)} goal(s) break the goal rules", err=True)
        raise typer.Exit(code=2)
    depths, areas = goals.depths * 1e3, goals.areas * 1e4
    typer.echo(
        f"ok: all {len(goals)} goal(s) pass the goal rules (depth "
        f"{np.min(depths):.1f}-{np.max(depths):.1f} mm, area {np.min(areas):.0f}-"
        f"{np.max(areas):.0f} cm²)"
    )
