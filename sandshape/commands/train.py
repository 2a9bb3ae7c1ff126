"""``sandshape train``: train a TQC/SAC/TD3 policy on the batched env, or import an SB3 model."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path

import typer

from sandshape.commands import (
    EXIT_INTERRUPTED,
    EXIT_TERMINATED,
    height_source_option,
    only_with,
    robot_option,
    sand_model_option,
    user_errors,
)
from sandshape.errors import ConfigError


@user_errors
def train(
    out: Path = typer.Option(Path("runs/rl"), "--out", help="Run folder (policy files, logs)."),
    resume: Path = typer.Option(
        None, "--resume", help="Continue the run saved in this folder (its own settings)."
    ),
    recipe: str = typer.Option(
        "rl",
        "--recipe",
        help="'rl' (off-policy RL with a planner warm start, --preset/--variant) or 'dagger' "
        "(the MPC planner labels the learner's states; binned actions and a stop).",
    ),
    preset: str = typer.Option(
        "fast", "--preset", help="'paper' (the paper's hyperparameters) or 'fast' (CPU preset)."
    ),
    variant: str = typer.Option(
        None, "--variant", help="A paper variant: DELTA, PROG, NO-M, ABL-CNN, ABL-IMG, SAC, TD3."
    ),
    algo: str = typer.Option(None, "--algo", help="tqc, sac or td3."),
    reward: str = typer.Option(None, "--reward", help="Shaping reward: delta or prog."),
    no_movement: bool = typer.Option(
        False, "--no-movement", help="Drop the goal-area movement reward (NO-M)."
    ),
    encoder: str = typer.Option(
        None,
        "--encoder",
        help="gated (paper), cnn (ABL-CNN), img (ABL-IMG), compact, compact-cnn, compact-img "
        "(the CPU preset's), patch, or ego (patch plus a window on the tool: the shipped "
        "policies').",
    ),
    steps: int = typer.Option(None, "--steps", help="Environment transitions (all envs)."),
    envs: int = typer.Option(None, "--envs", help="Boxes in the batched VecEnv."),
    seed: int = typer.Option(None, "--seed", help="Seed of networks, episodes and the split."),
    demos: int = typer.Option(None, "--demos", help="Demonstration episodes (0: none)."),
    demonstrator: str = typer.Option(
        None,
        "--demonstrator",
        help="Planner that demonstrates, as a method spec (default bcpp:tool_depth=lowest), e.g. "
        "mpc:preset=fast.",
    ),
    demo_noise: float = typer.Option(
        None, "--demo-noise", help="Std of the noise on half the demonstrations' actions."
    ),
    bc_steps: int = typer.Option(None, "--bc-steps", help="Behaviour-cloning gradient steps."),
    eval_every: int = typer.Option(None, "--eval-every", help="Transitions between validations."),
    eval_episodes: int = typer.Option(
        None, "--eval-episodes", help="Validation episodes (held-out training goals)."
    ),
    rounds: int = typer.Option(
        None, "--rounds", help="dagger: rounds, round 0 the teacher's own (more with --resume)."
    ),
    episodes: int = typer.Option(
        None, "--episodes", help="dagger: learner episodes per round after round 0."
    ),
    first_episodes: int = typer.Option(
        None, "--first-episodes", help="dagger: the teacher's episodes in round 0."
    ),
    teacher: str = typer.Option(
        None, "--teacher", help="dagger: the labelling planner (default mpc:oracle=true)."
    ),
    hold_out_family: str = typer.Option(
        None,
        "--hold-out-family",
        help="Leave this goal family out of training and validation (a "
        "leave-one-family-out generalisation run).",
    ),
    require_clean: bool = typer.Option(
        False,
        "--require-clean",
        help="Refuse to train from a git checkout with uncommitted changes (a policy file "
        "records the commit, marked -dirty otherwise).",
    ),
    minutes: float = typer.Option(
        0.0, "--minutes", help="Stop and save after this much wall time (0: no limit)."
    ),
    import_sb3: Path = typer.Option(
        None, "--import-sb3", help="Convert an SB3 .zip model to a policy file in --out."
    ),
    trust: bool = typer.Option(
        False, "--trust", help="Allow --import-sb3: an SB3 .zip unpickles (runs) code on load."
    ),
    height_source: str = height_source_option(" in training", default=None),
    robot: str = robot_option(" in training", default=None),
    sand_model: str = sand_model_option(default=None),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Show a progress bar."),
) -> None:
    """Train a policy; validation on held-out training goals, checkpoints, Ctrl-C saves."""
    from rich.console import Console

    from sandshape.atomic import Output, prepare_outputs

    console = Console()
    command = "sandshape " + shlex.join(sys.argv[1:]) if sys.argv[1:] else "sandshape train"
    # The run folder is checked before the (long) setup: a regular file or a path under one,
    # a read-only place, or a folder holding the model to import.
    if import_sb3 is not None:
        spec = Output("--out", out / "imported.safetensors")
    elif resume is not None:
        spec = Output("--resume", resume, kind="folder", members=("*",))
    else:
        spec = Output("--out", out, kind="folder", members=("*",))
    prepare_outputs([spec], {"--import-sb3": import_sb3})
    if import_sb3 is not None:
        from sandshape.rl.actor import import_sb3_zip

        path = import_sb3_zip(
            import_sb3, out / "imported.safetensors", algo or "tqc", trust, {"command": command}
        )
        console.print(f"policy written to {path}", markup=False)
        return

    from sandshape.provenance import git_revision
    from sandshape.rl.config import variant_config
    from sandshape.rl.train import Trainer

    if require_clean and git_revision().endswith("-dirty"):
        raise ConfigError(
            "the git checkout has uncommitted changes (--require-clean); commit them first"
        )
    run_options = {"command": command, "progress": progress, "max_minutes": minutes}
    chosen = recipe_of(resume) if resume is not None else recipe.strip().lower()
    rl_only = {"--variant": variant, "--algo": algo, "--demos": demos}
    only_with("--recipe rl", chosen == "rl", rl_only)
    dagger_only = {"--rounds": rounds, "--teacher": teacher, "--first-episodes": first_episodes}
    only_with("--recipe dagger", chosen == "dagger", dagger_only)
    if resume is not None and recipe_of(resume) == "dagger":
        from sandshape.rl.dagger import DaggerTrainer

        trainer = DaggerTrainer.resume(resume, steps=steps, rounds=rounds, **run_options)
    elif resume is not None:
        trainer = Trainer.resume(resume, steps=steps, **run_options)
    elif recipe == "dagger":
        trainer = _dagger_trainer(
            out,
            run_options,
            steps=steps,
            envs=envs,
            seed=seed,
            encoder=encoder,
            rounds=rounds,
            episodes=episodes,
            first_episodes=first_episodes,
            teacher=teacher,
            eval_episodes=eval_episodes,
            height_source=height_source,
            robot=robot,
            sand_model=sand_model,
            hold_out_family=hold_out_family,
        )
    elif recipe != "rl":
        raise ConfigError(f"unknown recipe {recipe!r}; choose from rl, dagger")
    else:
        config = variant_config(
            preset,
            variant,
            algo=algo,
            reward=reward,
            movement=False if no_movement else None,
            encoder=encoder,
            steps=steps,
            envs=envs,
            seed=seed,
            demos=demos,
            demonstrator=demonstrator,
            demo_noise=demo_noise,
            bc_steps=bc_steps,
            eval_every=eval_every,
            eval_episodes=eval_episodes,
            height_source=height_source,
            robot=robot,
            sand_model=sand_model,
            hold_out_family=hold_out_family,
        )
        trainer = Trainer(config, out, **run_options)
    result = trainer.run()
    _print_result(console, result)
    if result.interrupted:
        # The run is saved (each file atomically), but it did not finish: a script must see it.
        raise typer.Exit(code=EXIT_TERMINATED if result.terminated else EXIT_INTERRUPTED)


def recipe_of(run: Path) -> str:
    """The recipe of the run saved in folder ``run`` ("rl" for runs before recipes)."""
    from sandshape.rl.checkpoint import read_json
    from sandshape.rl.train import CONFIG_FILE

    path = run / CONFIG_FILE
    return str(read_json(path, "training config").get("recipe", "rl")) if path.is_file() else "rl"


def _dagger_trainer(out: Path, run_options: dict, **options):
    """A fresh dagger run from the options given (None: the recipe's default)."""
    from dataclasses import replace

    from sandshape.rl.dagger import DaggerTrainer
    from sandshape.rl.dagger_config import DaggerConfig

    config = replace(DaggerConfig(), **{k: v for k, v in options.items() if v is not None})
    return DaggerTrainer(config, out, **run_options)


_FORMATS = {"height_diff_mm": ".2f", "changed_pct": ".1f", "execution_steps": ".1f"}
"""How many digits each metric shows in the validation table."""


def _print_result(console, result) -> None:
    from rich.markup import escape
    from rich.table import Table

    from sandshape.episodes.metrics import METRICS, PAPER_METRICS

    table = Table(title="validation (held-out training goals)")
    headings = [METRICS[name].heading for name in PAPER_METRICS]
    for column in ("steps", "updates", "wall [min]", *headings):
        # escaped: rich would read the units "[mm]" as markup tags and drop them
        table.add_column(escape(column), justify="right")
    rows = [("B-CPP", "", "", result.reference)] if result.reference else []
    if result.teacher_reference:
        rows.append(("MPC", "", "", result.teacher_reference))
    rows += [
        (str(h["steps"]), str(h["updates"]), f"{h['wall_time_s'] / 60:.1f}", h)
        for h in result.history[-8:]
    ]
    for steps, updates, wall, m in rows:
        table.add_row(
            steps,
            updates,
            wall,
            *(f"{m[name]:{_FORMATS[name]}}" for name in PAPER_METRICS),
        )
    console.print(table)
    state = "interrupted, saved" if result.interrupted else "done"
    console.print(
        f"{state}: {result.steps} steps, {result.updates} updates, "
        f"{result.wall_time_s / 60:.1f} min; best policy {result.best_policy}; "
        f"resume with --resume {result.out}",
        markup=False,
    )
