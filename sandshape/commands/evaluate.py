"""``sandshape evaluate``: paired episodes of several methods, the paper's table, files, plots."""

from __future__ import annotations

from pathlib import Path

import typer

from sandshape.commands import user_errors


@user_errors
def evaluate(
    method: str = typer.Option(
        "bcpp,rand",
        "--method",
        help="Comma-separated methods; the first is tested against each other one.",
    ),
    goals: Path = typer.Option(
        None, "--goals", help="Goal set file; default the shipped test set goals/test.npz."
    ),
    episodes: int = typer.Option(100, "--episodes", help="Number of paired episodes."),
    seed: int = typer.Option(0, "--seed", help="Seed of goals, placements and starts."),
    json_path: Path = typer.Option(None, "--json", help="Write summary and per-episode JSON."),
    csv_path: Path = typer.Option(None, "--csv", help="Write per-episode CSV."),
    plots: Path = typer.Option(None, "--plots", help="Directory for PNG plots."),
    workers: int = typer.Option(1, "--workers", help="Parallel processes (same results)."),
    batch_size: int = typer.Option(50, "--batch-size", help="Episodes per simulator batch."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
    mismatch: bool = typer.Option(
        False,
        "--mismatch",
        help="Run on a perturbed sand (repose, material, start bed); planners keep the nominal.",
    ),
) -> None:
    """Evaluate methods on the same paired episodes and report Height Diff, Changed, Execution."""
    from rich.console import Console

    from sandshape.evaluate import EvalConfig, parse_methods, report
    from sandshape.evaluate import evaluate as run_evaluation
    from sandshape.goals import default_goal_set_path, load_goal_set

    names = parse_methods(method)
    from sandshape.evaluate.mismatch import MismatchConfig

    config = EvalConfig(
        episodes=episodes,
        seed=seed,
        batch_size=batch_size,
        workers=workers,
        mismatch=MismatchConfig() if mismatch else None,
    )
    goal_set = load_goal_set(goals if goals is not None else default_goal_set_path("test"))
    result = run_evaluation(names, goal_set, config, progress=progress)
    console = Console()
    report.print_report(result, console)
    if json_path:
        console.print(f"JSON written to {report.write_json(result, json_path)}")
    if csv_path:
        console.print(f"CSV written to {report.write_csv(result, csv_path)}")
    if plots:
        bars = report.plot_metrics(result, plots / "metrics.png")
        report.plot_episodes(result, plots, goal_set.cell_size)
        console.print(f"plots written to {bars.parent}/ (metrics.png, episode_*.png)")
