"""Reports of an evaluation: terminal tables, JSON and CSV of every episode, PNG plots."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sandshape.evaluate.harness import METRIC_NAMES, Evaluation
from sandshape.evaluate.stats import Summary, mann_whitney_p, significance_stars

METRIC_LABELS = {
    "height_diff_mm": "Height Diff [mm]",
    "changed_pct": "Changed [%]",
    "execution_steps": "Execution [steps]",
}


def summary_rows(evaluation: Evaluation, episodes: np.ndarray | None = None) -> list[dict]:
    """One row per method: mean, std and the test against the first method, per metric.

    ``episodes`` selects a subset of episode positions (e.g. one goal family).
    """
    first = evaluation.methods[0]
    rows = []
    for method in evaluation.methods:
        values = evaluation.results[method].values
        row: dict = {"method": method}
        for metric in METRIC_NAMES:
            mine = values[metric] if episodes is None else values[metric][episodes]
            row[metric] = asdict(Summary.of(mine))
            if method != first:
                ref = evaluation.results[first].values[metric]
                ref = ref if episodes is None else ref[episodes]
                row[metric]["p_vs_first"] = mann_whitney_p(ref, mine)
        rows.append(row)
    return rows


def family_of_episodes(evaluation: Evaluation) -> np.ndarray:
    """Goal family of every episode (the same for every method)."""
    first = evaluation.results[evaluation.methods[0]]
    return evaluation.families[first.values["goal_index"]]


def _cell(entry: dict) -> str:
    stars = significance_stars(entry.get("p_vs_first", 1.0))
    return f"{entry['mean']:.2f} ± {entry['std']:.2f}" + (f" {stars}" if stars else "")


def render_table(evaluation: Evaluation, title: str, episodes: np.ndarray | None = None):
    """A rich table like the paper's Table I."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column("Method")
    for metric in METRIC_NAMES:
        table.add_column(METRIC_LABELS[metric], justify="right")
    for row in summary_rows(evaluation, episodes):
        table.add_row(row["method"].upper(), *(_cell(row[m]) for m in METRIC_NAMES))
    return table


def print_report(evaluation: Evaluation, console=None) -> None:
    """Print the overall table and one per goal family."""
    from rich.console import Console

    console = console or Console()
    n = evaluation.config.episodes
    first = evaluation.methods[0].upper()
    world = ", perturbed sand (model mismatch)" if evaluation.config.mismatch else ""
    title = f"{n} paired episodes, seed {evaluation.config.seed}{world}"
    console.print(render_table(evaluation, title))
    families = family_of_episodes(evaluation)
    for family in sorted(set(families.tolist())):
        subset = np.flatnonzero(families == family)
        console.print(render_table(evaluation, f"{family} ({subset.size} episodes)", subset))
    console.print(
        f"Mann-Whitney U (two-sided) of {first} against each other method: "
        f"** p < 0.01, *** p < 0.001.  Wall time {evaluation.wall_time_s:.1f} s."
    )


def to_json(evaluation: Evaluation) -> dict:
    """Everything of an evaluation but the height maps, JSON-ready."""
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
        "config": asdict(evaluation.config),
        "methods": evaluation.methods,
        "summary": summary_rows(evaluation),
        "per_family": per_family,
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


def write_json(evaluation: Evaluation, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_json(evaluation), indent=1) + "\n")
    return path


def write_csv(evaluation: Evaluation, path: Path) -> Path:
    """One row per (method, episode)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    families = family_of_episodes(evaluation)
    keys = list(next(iter(evaluation.results.values())).values)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["method", *keys, "family"])
        for method, result in evaluation.results.items():
            for i in range(len(result.values["episode"])):
                writer.writerow([method, *(result.values[k][i].item() for k in keys), families[i]])
    return path


def plot_metrics(evaluation: Evaluation, path: Path) -> Path:
    """Bars of mean ± std per method, one panel per metric, with significance marks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary_rows(evaluation)
    fig, axes = plt.subplots(1, len(METRIC_NAMES), figsize=(4 * len(METRIC_NAMES), 3.4))
    names = [row["method"].upper() for row in rows]
    colours = plt.cm.tab10(np.arange(len(rows)))
    for ax, metric in zip(axes, METRIC_NAMES, strict=True):
        means = [row[metric]["mean"] for row in rows]
        stds = [row[metric]["std"] for row in rows]
        bars = ax.bar(names, means, yerr=stds, capsize=4, color=colours)
        for bar, row in zip(bars, rows, strict=True):
            stars = significance_stars(row[metric].get("p_vs_first", 1.0))
            if stars:
                ax.annotate(
                    stars,
                    (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                    ha="center",
                    va="bottom",
                    xytext=(0, 8),
                    textcoords="offset points",
                )
        ax.set_title(METRIC_LABELS[metric])
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{evaluation.config.episodes} paired episodes (mean ± std)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_episodes(evaluation: Evaluation, directory: Path, cell_size: float) -> list[Path]:
    """For each kept episode: goal, each method's final map and its difference, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    first = evaluation.results[evaluation.methods[0]]
    for episode, (goal, _) in sorted(first.snapshots.items()):
        rows = len(evaluation.methods)
        fig, axes = plt.subplots(rows, 3, figsize=(10, 3.1 * rows), squeeze=False)
        extent_cm = [0, goal.shape[1] * cell_size * 100, 0, goal.shape[0] * cell_size * 100]
        for r, method in enumerate(evaluation.methods):
            goal_map, final = evaluation.results[method].snapshots[episode]
            lo = min(goal_map.min(), final.min()) * 1000
            hi = max(goal_map.max(), final.max()) * 1000
            panels = [
                (goal_map * 1000, "goal [mm]", "viridis", lo, hi),
                (final * 1000, f"{method.upper()} final [mm]", "viridis", lo, hi),
                ((final - goal_map) * 1000, "final − goal [mm]", "RdBu_r", -15, 15),
            ]
            for ax, (image, title, cmap, vmin, vmax) in zip(axes[r], panels, strict=True):
                shown = ax.imshow(
                    image, origin="lower", cmap=cmap, vmin=vmin, vmax=vmax, extent=extent_cm
                )
                ax.set_title(title, fontsize=9)
                ax.set_xlabel("x [cm]", fontsize=8)
                ax.set_ylabel("y [cm]", fontsize=8)
                fig.colorbar(shown, ax=ax, fraction=0.046)
        fig.suptitle(f"episode {episode}")
        fig.tight_layout()
        path = directory / f"episode_{episode:03d}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written
