"""``run_study``: the trials of a study as Ray Tune trials, the baselines as Ray tasks, then
the tables, the Fig. 5 curves, a JSON of everything and a markdown report.

Layout under ``out``::

    tune/<experiment>/            Ray Tune's own experiment folder (trial results, checkpoints)
    runs/<budget>/<trial>/        each trial's run folder (as ``sandshape train --out``)
    study.json  report.md  fig5_algorithms.png

The experiment's name is derived from the trials, the budget and the test episodes, so the same
command resumes the same experiment; a finished trial's run folder is reused by any later
study with the same budget.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from sandshape.atomic import write_text_atomic
from sandshape.errors import ClusterError, ConfigError
from sandshape.evaluate.ray_backend import ray_session, require_ray
from sandshape.reproduce import tables as tb
from sandshape.reproduce.study import (
    STUDY_VARIANTS,
    Budget,
    Trial,
    plan_trials,
    select_variants,
)
from sandshape.reproduce.trial import result_file, run_trial, trial_params

JSON_FILE, REPORT_FILE, FIGURE_FILE = "study.json", "report.md", "fig5_algorithms.png"


@dataclass(frozen=True)
class StudyConfig:
    """One ``sandshape reproduce``.

    Parameters
    ----------
    out : pathlib.Path
        Study folder.
    variants : str
        Study variants or aliases, comma-separated (see
        :func:`~sandshape.reproduce.study.select_variants`).
    seeds : tuple of int, optional
        Seeds of every variant; None: three for the Fig. 5 variants, one for the others.
    budget : Budget
        Training per trial.
    address : str, optional
        Ray cluster to join; None starts (and stops) a local instance.
    cpus : int, optional
        CPUs of the local instance (default: all cores).
    cpus_per_trial : float
        CPUs Tune reserves for each trial.
    eval_seed : int
        Seed of the paired test episodes.
    test_episodes : int, optional
        Paired test episodes; default the budget's.
    """

    out: Path
    variants: str = "all"
    seeds: tuple[int, ...] | None = None
    budget: Budget = None  # type: ignore[assignment]
    address: str | None = None
    cpus: int | None = None
    cpus_per_trial: float = 1.0
    eval_seed: int = 0
    test_episodes: int | None = None

    def __post_init__(self) -> None:
        if self.budget is None:
            from sandshape.reproduce.study import BUDGETS

            object.__setattr__(self, "budget", BUDGETS["quick"])
        if not 0 < self.cpus_per_trial <= 1024:
            raise ConfigError(f"cpus per trial must lie in (0, 1024], got {self.cpus_per_trial}")
        if self.cpus is not None and not 1 <= self.cpus <= 4096:
            raise ConfigError(f"cpus must lie in [1, 4096], got {self.cpus}")
        local = self.cpus if self.cpus is not None else (os.cpu_count() or 1)
        if self.address is None and self.cpus_per_trial > local:
            # Ray Tune would wait forever for a trial that no node can place
            raise ConfigError(
                f"cpus per trial ({self.cpus_per_trial:g}) exceed the {local} CPUs of the local "
                "Ray instance: no trial could ever start"
            )
        if self.test_episodes is not None and not 1 <= self.test_episodes <= 100_000:
            raise ConfigError(f"test episodes must lie in [1, 100000], got {self.test_episodes}")

    @property
    def episodes(self) -> int:
        return self.test_episodes or self.budget.test_episodes

    def trials(self) -> list[Trial]:
        return plan_trials(select_variants(self.variants), self.seeds)


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during the trials: Tune has saved the experiment, which the same command
    resumes (finished trials are not run again)."""

    def __init__(self, experiment: Path) -> None:
        super().__init__(str(experiment))
        self.experiment = experiment


def experiment_name(config: StudyConfig, trials: list[Trial]) -> str:
    """A stable name of the experiment: the same trials, budget and test episodes, the same
    name (so the same command resumes it)."""
    key = json.dumps([[t.trial_id for t in trials], asdict(config.budget), config.episodes,
                      config.eval_seed], default=str)  # fmt: skip
    return f"study-{config.budget.label}-{hashlib.sha256(key.encode()).hexdigest()[:8]}"


def _trainable(config: dict[str, Any]) -> None:
    run_trial(config["trial"])


def _trial_name(trial) -> str:
    return trial.config["trial"]["trial_id"]


def run_tune(config: StudyConfig, trials: list[Trial], progress: bool) -> Path:
    """Fit (or resume) the Tune experiment of ``trials``; its folder.

    Raises
    ------
    StudyInterrupted
        On Ctrl-C, once Tune has saved the experiment.
    """
    from ray import tune

    storage = (config.out / "tune").resolve()
    name = experiment_name(config, trials)
    trainable = tune.with_resources(_trainable, {"cpu": config.cpus_per_trial})
    experiment = storage / name
    if tune.Tuner.can_restore(str(experiment)):
        tuner = tune.Tuner.restore(
            str(experiment), trainable, resume_unfinished=True, resume_errored=True
        )
    else:
        runs = (config.out / "runs" / config.budget.label).resolve()
        space = [
            trial_params(t, config.budget, runs / t.trial_id, config.episodes, config.eval_seed)
            for t in trials
        ]
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search(space)},
            tune_config=tune.TuneConfig(
                trial_name_creator=_trial_name, trial_dirname_creator=_trial_name
            ),
            run_config=tune.RunConfig(
                name=name,
                storage_path=str(storage),
                verbose=1 if progress else 0,
                failure_config=tune.FailureConfig(max_failures=1),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
            ),
        )
    with _graceful_ctrl_c() as interrupted:
        tuner.fit()
    if interrupted:
        raise StudyInterrupted(experiment)
    return experiment


@contextlib.contextmanager
def _graceful_ctrl_c() -> Iterator[list[int]]:
    """Ctrl-C during ``Tuner.fit`` as Tune's graceful stop (it saves the experiment and
    returns), recorded in the yielded list; a second Ctrl-C stops at once.

    Tune's own SIGINT handler stops as gracefully but leaves no trace of the signal (the
    interrupted trials then look unfinished or failed); its SIGUSR1 handler does the same stop,
    so Ctrl-C is recorded here and passed on as SIGUSR1 (main thread only, where handlers are).
    """
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def on_sigint(signum, frame) -> None:
        if received:
            raise KeyboardInterrupt
        received.append(signum)
        signal.raise_signal(signal.SIGUSR1)

    before = os.environ.get("TUNE_DISABLE_SIGINT_HANDLER")
    os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"
    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield received
    finally:
        signal.signal(signal.SIGINT, previous)
        if before is None:
            os.environ.pop("TUNE_DISABLE_SIGINT_HANDLER", None)
        else:
            os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = before


def _load_trials(config: StudyConfig, trials: list[Trial]) -> dict[str, dict]:
    runs = config.out / "runs" / config.budget.label
    found = {}
    for trial in trials:
        path = runs / trial.trial_id / result_file(config.episodes, config.eval_seed)
        if path.is_file():
            found[trial.trial_id] = json.loads(path.read_text(encoding="utf-8"))
    return found


def evaluate_baselines(config: StudyConfig) -> dict[str, tb.MethodResult]:
    """B-CPP and RAND on the study's paired test episodes (privileged heights), as Ray tasks."""
    from sandshape.env.config import EnvConfig
    from sandshape.env.sand_env import load_default_goals
    from sandshape.evaluate import EvalConfig, evaluate
    from sandshape.goals import sand_config_for

    goals = load_default_goals("test")
    evaluation = evaluate(
        ["bcpp", "rand"],
        goals,
        EvalConfig(episodes=config.episodes, seed=config.eval_seed, backend="ray"),
        EnvConfig(sand=sand_config_for(goals)),
    )
    return {
        label: replace(evaluation.results[name], method=label)
        for label, name in zip(tb.BASELINES, evaluation.methods, strict=True)
    }


def cluster_nodes(ray) -> list[dict[str, Any]]:
    """The live nodes of the cluster: id, IP address and CPUs of each."""
    return [
        {"id": n["NodeID"], "ip": n["NodeManagerAddress"], "cpus": n["Resources"].get("CPU", 0)}
        for n in ray.nodes()
        if n.get("Alive")
    ]


def run_study(config: StudyConfig, console=None, progress: bool = False) -> dict[str, Any]:
    """Train, evaluate and report a study; returns what ``study.json`` holds."""
    from rich.console import Console

    console = console or Console()
    require_ray()
    trials = config.trials()
    started = time.perf_counter()
    with ray_session(config.address, config.cpus) as ray:
        cpus = ray.cluster_resources().get("CPU", 0)
        nodes = cluster_nodes(ray)
        if config.cpus_per_trial > cpus:  # a cluster joined by address: known only now
            raise ClusterError(
                f"cpus per trial ({config.cpus_per_trial:g}) exceed the cluster's {cpus:g} "
                "CPUs: no trial could ever start"
            )
        experiment = run_tune(config, trials, progress)
        done = _load_trials(config, trials)
        missing = [t.trial_id for t in trials if t.trial_id not in done]
        if missing:
            raise ConfigError(
                f"{len(done)} of {len(trials)} trials finished ({', '.join(missing)} did not; "
                f"see {experiment}); run the same command again to resume"
            )
        baselines = evaluate_baselines(config)
    wall = time.perf_counter() - started
    study = assemble(config, trials, done, baselines, experiment, wall, cpus, nodes)
    write_outputs(config.out, study, console)
    return study


def _first_seed(trials: list[Trial], done: dict[str, dict]) -> dict[str, dict]:
    """The trial of each study variant that the tables use: its lowest seed."""
    chosen: dict[str, dict] = {}
    for trial in sorted(trials, key=lambda t: t.seed):
        chosen.setdefault(trial.variant.name, done[trial.trial_id])
    return chosen


def assemble(config, trials, done, baselines, experiment, wall, cpus, nodes=()) -> dict[str, Any]:
    """Everything a study found, JSON-ready: tables, curves, trials, timings, the nodes."""
    from sandshape.env.sand_env import load_default_goals
    from sandshape.evaluate import EvalConfig

    families = np.asarray(load_default_goals("test").families)
    eval_config = EvalConfig(episodes=config.episodes, seed=config.eval_seed)
    chosen = _first_seed(trials, done)
    rows = {name: tb.method_result(name, r["episodes"]) for name, r in chosen.items()}
    labels = {name: STUDY_VARIANTS[name].label for name in rows}
    tables = {}
    for spec in tb.TABLES:
        evaluation = tb.build_table(spec, rows, baselines, eval_config, families)
        if evaluation is None:
            continue
        tables[spec.key] = {
            "title": spec.title,
            "reference": labels.get(evaluation.methods[0], evaluation.methods[0]),
            "cells": tb.table_rows(evaluation, labels),
            "summary": tb.summary_rows(evaluation),
        }
    histories: dict[str, dict[int, list]] = {}
    for label, name in tb.CURVES.items():
        seeds = {t.seed: done[t.trial_id]["history"] for t in trials if t.variant.name == name}
        if seeds:
            histories[label] = seeds
    reward = tb.curves(histories)
    height_diff = tb.curves(histories, key="height_diff_mm")
    trial_hours = sum(r["wall_time_s"] for r in done.values()) / 3600
    return {
        "budget": asdict(config.budget),
        "test_episodes": config.episodes,
        "eval_seed": config.eval_seed,
        "experiment": str(experiment),
        "cpus": cpus,
        "nodes": list(nodes),
        "wall_time_s": round(wall, 1),
        "trials_per_hour": round(len(trials) / (wall / 3600), 2) if wall > 0 else None,
        "trial_training_hours": round(trial_hours, 3),
        "tables": tables,
        "curves": {"episode_return": reward, "height_diff_mm": height_diff},
        "paper_table_i": tb.PAPER_TABLE_I,
        "trials": {
            t.trial_id: {
                "variant": t.variant.name,
                "paper_variant": t.variant.variant,
                "height_source": t.variant.height_source,
                "seed": t.seed,
                **{k: done[t.trial_id][k] for k in ("steps", "updates", "wall_time_s")},
                "node": done[t.trial_id].get("node", {}),
                "test": {
                    m: float(np.mean(done[t.trial_id]["episodes"][m])) for m in tb.PAPER_METRICS
                },  # fmt: skip
                "history": done[t.trial_id]["history"],
            }
            for t in trials
        },
        "episodes": {
            **{name: r["episodes"] for name, r in chosen.items()},
            **{
                label: {k: v.tolist() for k, v in res.values.items() if k != "runtime_s"}
                for label, res in baselines.items()
            },  # fmt: skip
        },
    }


def render_markdown(study: dict[str, Any], figure: str | None) -> str:
    """The short markdown report of a study."""
    budget = study["budget"]
    minutes = f", {budget['minutes']:g} training minutes" if budget["minutes"] else ""
    lines = [
        "# sandshape reproduce",
        "",
        f"Budget `{budget['name']}` (preset `{budget['preset']}`, at most {budget['steps']} "
        f"steps{minutes} per trial); {len(study['trials'])} trials on {study['cpus']:g} CPUs in "
        f"{study['wall_time_s'] / 60:.1f} min ({study['trials_per_hour']} trials per hour); "
        f"{study['test_episodes']} paired test episodes (seed {study['eval_seed']}).",
        "",
        "Cells: mean ± std over the episodes, then the Mann-Whitney U mark (unpaired, as the "
        "paper) / the Wilcoxon signed-rank mark (paired) against the first row: ** p < 0.01, "
        "*** p < 0.001, - neither.",
    ]
    for table in study["tables"].values():
        lines += ["", f"## {table['title']}", "", tb.markdown_table(table["cells"])]
    lines += ["", "## The paper's Table I (its simulator, 6 M steps)", "",
              "| Method | Height Diff [mm] | Changed [%] | Execution [steps] |",
              "|---|---|---|---|"]  # fmt: skip
    lines += [f"| {name} | {hd} | {ch} | {ex} |"
              for name, (hd, ch, ex) in study["paper_table_i"].items()]  # fmt: skip
    lines += ["", "## Trials", "", "| trial | steps | updates | training [min] |"]
    lines += ["|---|---|---|---|"]
    lines += [
        f"| {tid} | {t['steps']} | {t['updates']} | {t['wall_time_s'] / 60:.1f} |"
        for tid, t in study["trials"].items()
    ]
    if figure:
        lines += ["", "## Fig. 5", "", f"![TQC vs SAC vs TD3]({figure})"]
    return "\n".join(lines) + "\n"


def write_outputs(out: Path, study: dict[str, Any], console) -> None:
    """study.json, the figure, report.md; print the tables."""
    figure = None
    reward, hd = study["curves"]["episode_return"], study["curves"]["height_diff_mm"]
    if reward:
        note = f"budget {study['budget']['name']}"
        figure = tb.plot_curves(reward, hd, out / FIGURE_FILE, note).name
    write_text_atomic(out / JSON_FILE, json.dumps(study, indent=1) + "\n")
    write_text_atomic(out / REPORT_FILE, render_markdown(study, figure))
    for table in study["tables"].values():
        console.print(tb.rich_table(table["title"], table["cells"]))
    console.print(
        "Marks: Mann-Whitney U / Wilcoxon signed-rank against the first row "
        "(** p < 0.01, *** p < 0.001).",
        markup=False,
    )
    console.print(
        f"{len(study['trials'])} trials in {study['wall_time_s'] / 60:.1f} min "
        f"({study['trials_per_hour']} per hour on {study['cpus']:g} CPUs); written to {out}/ "
        f"({JSON_FILE}, {REPORT_FILE}{', ' + FIGURE_FILE if figure else ''})",
        markup=False,
    )
