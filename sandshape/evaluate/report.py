"""Reports of an evaluation: terminal tables, JSON and CSV of every episode, PNG plots."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sandshape.atomic import atomic_write, real_path, write_text_atomic
from sandshape.episodes.arm_cost import FAIL_CHANGED_PCT
from sandshape.episodes.metrics import COMPACT_METRICS, METRICS, PAPER_METRICS, REPORTED_METRICS
from sandshape.evaluate.harness import Evaluation, display_name, family_of_episodes, scored
from sandshape.evaluate.stats import Summary, mann_whitney_p, significance_stars, wilcoxon_p
from sandshape.provenance import provenance
from sandshape.text import plural

METRIC_NAMES = PAPER_METRICS
METRIC_LABELS = {name: METRICS[name].heading for name in PAPER_METRICS}
#: Headings of every reported metric (the paper's, then what a real arm pays).
REPORTED_LABELS = {name: METRICS[name].heading for name in REPORTED_METRICS}
TRACKING_LABEL = METRICS["tracking_error_mm"].heading


def summary_rows(evaluation: Evaluation, episodes: np.ndarray | None = None) -> list[dict]:
    """One row per method: mean, std and the tests against the first method, per metric.

    ``p_vs_first`` is the Mann-Whitney U p-value (the paper's test, unpaired),
    ``p_wilcoxon_vs_first`` the Wilcoxon signed-rank p-value of the paired episodes. A cost
    (:func:`scored`) is summarised over the episodes that did not fail, and tested on them
    (Wilcoxon: on the pairs where neither failed); ``n`` says how many.
    ``episodes`` selects a subset of episode positions (e.g. one goal family).
    """
    first = evaluation.methods[0]
    ref_values = evaluation.results[first].values
    rows = []
    for method in evaluation.methods:
        values = evaluation.results[method].values
        row: dict = {"method": method}
        where = np.ones(len(values["episode"]), dtype=bool)
        if episodes is not None:
            where = np.zeros_like(where)
            where[episodes] = True
        for metric in REPORTED_METRICS:
            if metric not in values:  # a result file of an older version
                continue
            ok = where & scored(values, metric)
            row[metric] = asdict(Summary.of(values[metric][ok]))
            if row[metric]["n"] == 0:  # a cost of a method that failed every episode: none
                row[metric].update(mean=None, std=None)
            if method != first and metric in ref_values:
                ref_ok = where & scored(ref_values, metric)
                row[metric]["p_vs_first"] = mann_whitney_p(
                    ref_values[metric][ref_ok], values[metric][ok]
                )
                both = ok & ref_ok
                row[metric]["p_wilcoxon_vs_first"] = wilcoxon_p(
                    ref_values[metric][both], values[metric][both]
                )
        if "tracking_error_mm" in values:  # not a paper metric: summarised, not tested
            mine = values["tracking_error_mm"]
            row["tracking_error_mm"] = asdict(
                Summary.of(mine if episodes is None else mine[episodes])
            )
        if "reentries" in values:  # returns into the sand after an exit, counted in Execution
            mine = values["reentries"] if episodes is None else values["reentries"][episodes]
            row["reentries"] = {"total": int(mine.sum()), "episodes": int((mine > 0).sum())}
        rows.append(row)
    return rows


def has_tracking(evaluation: Evaluation) -> bool:
    """Whether any method's tool missed its commands (an arm); the kinematic tool never does."""
    return any(
        np.any(result.values.get("tracking_error_mm", 0.0) > 0)
        for result in evaluation.results.values()
    )


def _cell(entry: dict | None, metric: str = "") -> str:
    if entry is None:
        return "-"
    if metric == "failed_pct":  # a share of episodes: its std says nothing more
        return f"{entry['mean']:.0f}"
    if entry["n"] == 0:
        return "-"
    stars = significance_stars(entry.get("p_vs_first", 1.0))
    return f"{entry['mean']:.2f} ± {entry['std']:.2f}" + (f" {stars}" if stars else "")


def arm_metrics(details: bool = False) -> tuple[str, ...]:
    """What a real arm pays, as the terminal shows it beside the paper's metrics: the compact
    set (failures, path in the sand, arm time, outside disturbance), or with ``details``
    every reported one."""
    chosen = REPORTED_METRICS if details else COMPACT_METRICS
    return tuple(m for m in chosen if m not in PAPER_METRICS)


def render_table(
    evaluation: Evaluation,
    title: str,
    episodes: np.ndarray | None = None,
    metrics: tuple[str, ...] = PAPER_METRICS,
):
    """A rich table like the paper's Table I (``metrics``: others instead, such as
    :func:`arm_metrics`). The tracking error joins the paper's metrics where an arm missed."""
    from rich.markup import escape
    from rich.table import Table

    # Escaped: rich would read the units "[mm]", "[steps]" as markup tags and drop them.
    table = Table(title=escape(title))
    table.add_column("Method", overflow="fold")  # long names wrap, never cut
    for metric in metrics:
        table.add_column(escape(REPORTED_LABELS[metric]), justify="right")
    tracking = metrics == PAPER_METRICS and has_tracking(evaluation)
    if tracking:
        table.add_column(escape(TRACKING_LABEL), justify="right")
    for row in summary_rows(evaluation, episodes):
        cells = [_cell(row.get(m), m) for m in metrics]
        if tracking:
            cells.append(_cell(row["tracking_error_mm"]))
        table.add_row(escape(display_name(row["method"])), *cells)
    return table


def render_tests_table(evaluation: Evaluation):
    """p-values of the first method against each other one: Mann-Whitney U and Wilcoxon."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(f"p-values against {display_name(evaluation.methods[0])}"))
    table.add_column("Method", overflow="fold")
    for metric in METRIC_NAMES:
        table.add_column(escape(REPORTED_LABELS[metric]) + " MW / Wilcoxon", justify="right")
    for row in summary_rows(evaluation)[1:]:
        cells = [
            f"{row[m]['p_vs_first']:.2g} / {row[m]['p_wilcoxon_vs_first']:.2g}"
            for m in METRIC_NAMES
        ]
        table.add_row(escape(display_name(row["method"])), *cells)
    return table


def arm_note(evaluation: Evaluation) -> str:
    """What the failures and the arm's costs mean, with the speed limits used."""
    speed = evaluation.config.arm_speed
    return (
        f"Failures: episodes that never entered the sand or changed less than "
        f"{FAIL_CHANGED_PCT:.0f} % of the goal area; Execution, Path and Arm time average the "
        "other episodes. Path in sand: moves that start or end in the sand. Arm time: every "
        f"step a point-to-point move at {speed.sand_speed * 1e3:g} mm/s touching the sand, "
        f"{speed.air_speed * 1e3:g} mm/s above it, {speed.acceleration:g} m/s^2. Outside |dh|: "
        "mean height change of the cells outside the goal area."
    )


def print_report(evaluation: Evaluation, console=None, details: bool = False) -> dict:
    """Print the overall tables, one per goal family and the IQM intervals (``details``: every
    reported metric, not only the compact set); returns the intervals
    (:func:`~sandshape.evaluate.intervals.interval_summary`) for :func:`to_json`."""
    from rich.console import Console

    from sandshape.evaluate.intervals import interval_summary

    console = console or Console()
    n = evaluation.config.episodes
    first = display_name(evaluation.methods[0])
    world = ", perturbed sand (model mismatch)" if evaluation.config.mismatch else ""
    title = f"{n} paired episodes, seed {evaluation.config.seed}{world}"
    console.print(render_table(evaluation, title))
    console.print(
        render_table(evaluation, f"{title}: what a real arm pays", None, arm_metrics(details))
    )
    families = family_of_episodes(evaluation)
    for family in sorted(set(families.tolist())):
        subset = np.flatnonzero(families == family)
        name = f"{family} ({plural(subset.size, 'episode')})"
        console.print(render_table(evaluation, name, subset))
        if details:
            console.print(render_table(evaluation, name, subset, arm_metrics(details)))
    if len(evaluation.methods) > 1:
        console.print(render_tests_table(evaluation))
    console.print(
        "Execution counts to the last step in the sand; re-entries (returns after three steps "
        "out): "
        + ", ".join(
            f"{display_name(row['method'])} {row['reentries']['total']} in "
            f"{plural(row['reentries']['episodes'], 'episode')}"
            for row in summary_rows(evaluation)
            if "reentries" in row
        ),
        markup=False,
    )
    console.print(
        f"Marks: Mann-Whitney U (two-sided, unpaired, as in the paper) of {first} against each "
        "other method: ** p < 0.01, *** p < 0.001. The Wilcoxon signed-rank test uses the "
        f"pairing of the episodes.  Wall time {evaluation.wall_time_s:.1f} s ("
        + ", ".join(
            f"{display_name(m)} {evaluation.results[m].wall_time_s / n * 1000:.1f} ms/episode"
            for m in evaluation.methods
        )
        + ").",
        markup=False,
    )
    console.print(arm_note(evaluation), markup=False)
    intervals = interval_summary([evaluation])
    print_intervals(intervals, console, details)
    return intervals


def print_intervals(intervals: dict, console, details: bool = False) -> None:
    """The IQM tables of :func:`~sandshape.evaluate.intervals.interval_summary`: Height Diff,
    or with ``details`` every metric that has intervals."""
    from sandshape.evaluate.intervals import INTERVAL_METRICS, render_interval_table

    for metric in INTERVAL_METRICS if details else ("height_diff_mm",):
        console.print(render_interval_table(intervals, metric))
    console.print(
        "IQM: mean of the middle 50 % of the episodes; intervals: percentile bootstrap over "
        f"{intervals['resamples']} resamples stratified by goal family (seeded); P(better): "
        "probability that an episode of the method beats one of the first method, per family, "
        "averaged (rliable's protocol).",
        markup=False,
    )


def to_json(evaluation: Evaluation, intervals: dict | bool = True) -> dict:
    """Everything of an evaluation but the height maps, JSON-ready.

    ``intervals``: the IQM intervals to include (computed when True, left out when False).
    """
    if intervals is True:
        from sandshape.evaluate.intervals import interval_summary

        intervals = interval_summary([evaluation])
    families = family_of_episodes(evaluation)
    per_family = {
        family: summary_rows(evaluation, np.flatnonzero(families == family))
        for family in sorted(set(families.tolist()))
    }
    episodes = {
        method: {key: value.tolist() for key, value in result.values.items() if key != "runtime_s"}
        for method, result in evaluation.results.items()
    }
    return {
        "provenance": provenance(),
        "config": asdict(evaluation.config),
        "environment": _environment(evaluation),
        "methods": evaluation.methods,
        "summary": summary_rows(evaluation),
        "per_family": per_family,
        **({"intervals": intervals} if intervals else {}),
        "families": families.tolist(),
        "episodes": episodes,
        "timing": {
            method: {
                "wall_time_s": result.wall_time_s,
                "runtime_s_per_episode": result.values["runtime_s"].tolist(),
            }
            for method, result in evaluation.results.items()
        },
    }


def _environment(evaluation: Evaluation) -> dict:
    """What the methods observed and what moved the tool."""
    env = evaluation.env_config
    if env is None:
        return {}
    found = {"height_source": env.height_source, "robot": env.robot,
             "sand_model": env.sand.model_name}  # fmt: skip
    # the settings given as options (--obs name:key=value); defaults are not repeated
    for name in ("height_source_options", "robot_options"):
        if getattr(env, name):
            found[name] = dict(getattr(env, name))
    return found


def write_json(evaluation: Evaluation, path: Path, intervals: dict | bool = True) -> Path:
    """Write ``to_json`` atomically; returns the real path written."""
    return write_text_atomic(path, json.dumps(to_json(evaluation, intervals), indent=1) + "\n")


def write_csv(evaluation: Evaluation, path: Path) -> Path:
    """One row per (method, episode)."""
    families = family_of_episodes(evaluation)
    keys = list(next(iter(evaluation.results.values())).values)
    with atomic_write(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["method", *keys, "family"])
        for method, result in evaluation.results.items():
            for i in range(len(result.values["episode"])):
                writer.writerow([method, *(result.values[k][i].item() for k in keys), families[i]])
    return real_path(path)


def plot_metrics(evaluation: Evaluation, path: Path) -> Path:
    """Bars of mean ± std per method, one panel per metric, with significance marks."""
    from sandshape.viz import plot_metric_bars

    rows = summary_rows(evaluation)
    metrics = [m for m in COMPACT_METRICS if all(m in row for row in rows)]
    for row in rows:
        row["label"] = display_name(row["method"])
        for metric in metrics:
            row[metric]["stars"] = significance_stars(row[metric].get("p_vs_first", 1.0))
        if "failed_pct" in row:  # a share of episodes: no spread to draw
            row["failed_pct"].pop("std")
    title = (
        f"{evaluation.config.episodes} paired episodes (mean ± std; Execution, Path and Arm "
        "time over the episodes that did not fail)"
    )
    return plot_metric_bars(rows, metrics, REPORTED_LABELS, title, path, columns=4)


def plot_episodes(evaluation: Evaluation, directory: Path, cell_size: float) -> list[Path]:
    """For each kept episode: goal, each method's final map and its difference, side by side."""
    from sandshape.sim.config import SandConfig
    from sandshape.viz import plot_episode_maps

    directory = Path(directory)
    first = evaluation.results[evaluation.methods[0]]
    written = []
    for episode, (goal, _) in sorted(first.snapshots.items()):
        config = SandConfig(grid_shape=goal.shape, cell_size=cell_size)
        panels = [
            (display_name(m), *evaluation.results[m].snapshots[episode]) for m in evaluation.methods
        ]
        path = directory / f"episode_{episode:03d}.png"
        written.append(plot_episode_maps(panels, f"episode {episode}", path, config))
    return written
