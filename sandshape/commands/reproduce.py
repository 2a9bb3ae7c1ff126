"""``sandshape reproduce``: the paper's Tables I-II and Fig. 5 as one Ray Tune study."""

from __future__ import annotations

from pathlib import Path

import typer

from sandshape.commands import EXIT_INTERRUPTED, user_errors


@user_errors
def reproduce(
    out: Path = typer.Option(Path("results/reproduce"), "--out", help="Study folder."),
    variants: str = typer.Option(
        "all",
        "--variants",
        help="Study variants, comma-separated: DELTA-HR, PROG-HR, NO-M-HR, DELTA-HP, PROG-HP, "
        "NO-M-HP, ABL-CNN, ABL-IMG, SAC, TD3, or DELTA / PROG / NO-M (both height sources), "
        "TQC (DELTA-HP), table1, table2, fig5, all.",
    ),
    seeds: str = typer.Option(
        None,
        "--seeds",
        help="Seeds of every variant, e.g. 0,1,2 (default: 0, and 0,1,2 for the Fig. 5 "
        "variants DELTA-HP, SAC and TD3).",
    ),
    budget: str = typer.Option(
        None,
        "--budget",
        help="Training per trial: quick (5 training minutes each, the CPU recipe), paper "
        "(6 M steps, the paper's hyperparameters), a step count (20000, 50k, 2M) or minutes "
        "(30min, 1.5h) of the quick recipe.",
    ),
    quick: bool = typer.Option(False, "--quick", help="Same as --budget quick."),
    episodes: int = typer.Option(
        None, "--episodes", help="Paired test episodes (default: 50 quick, 100 otherwise)."
    ),
    eval_seed: int = typer.Option(0, "--eval-seed", help="Seed of the paired test episodes."),
    address: str = typer.Option(
        None, "--address", help="Ray cluster to join (default: start a local Ray instance)."
    ),
    cpus: int = typer.Option(None, "--cpus", help="CPUs of the local Ray instance (all)."),
    cpus_per_trial: float = typer.Option(1.0, "--cpus-per-trial", help="CPUs per trial."),
    progress: bool = typer.Option(
        False, "--progress/--no-progress", help="Show Ray Tune's progress table."
    ),
) -> None:
    """Train every variant x seed of the paper's Tables I-II and Fig. 5 as Ray Tune trials,
    evaluate them and the baselines on the same paired episodes, write the tables."""
    from rich.console import Console

    from sandshape.atomic import Output, prepare_outputs
    from sandshape.commands import check_seed
    from sandshape.errors import ConfigError
    from sandshape.evaluate.ray_backend import require_ray
    from sandshape.evaluate.seeds import parse_seeds
    from sandshape.reproduce.run import StudyConfig, StudyInterrupted, run_study
    from sandshape.reproduce.study import parse_budget

    # the output folder is checked first: before Ray is even imported (seconds)
    prepare_outputs([Output("--out", out, kind="folder", members=("*",))])
    require_ray()  # without Ray: one line saying how to install it
    if quick and budget is not None and budget.strip().lower() != "quick":
        raise ConfigError("--quick and --budget name two budgets; give one")
    check_seed(eval_seed, "--eval-seed")
    config = StudyConfig(
        out=out,
        variants=variants,
        seeds=tuple(parse_seeds(seeds)) if seeds is not None else None,
        budget=parse_budget("quick" if quick or budget is None else budget),
        address=address,
        cpus=cpus,
        cpus_per_trial=cpus_per_trial,
        eval_seed=eval_seed,
        test_episodes=episodes,
    )
    config.trials()  # an unknown variant fails here, before Ray starts
    try:
        run_study(config, Console(), progress=progress)
    except StudyInterrupted as stop:
        typer.echo(
            f"interrupted, saved: Ray Tune's experiment {stop.experiment}; run the same command "
            "again to resume it (finished trials are not run again)",
            err=True,
        )
        raise typer.Exit(code=EXIT_INTERRUPTED) from None
