"""Several seeds of one evaluation: the mean over seeds and the per-seed spread.

Each seed draws its own paired episodes (goals, placements, starts). A method's number is the
mean of its per-seed means; the spread is the lowest and highest per-seed mean (and their
standard deviation), which says how much the table would move with another draw of the same
size. The Wilcoxon test against the first method pools the paired episodes of all seeds
(within a seed, episode ``k`` is the same for every method).
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sandshape.atomic import atomic_write, real_path, write_text_atomic
from sandshape.episodes.metrics import PAPER_METRICS, REPORTED_METRICS
from sandshape.evaluate.harness import Evaluation, scored
from sandshape.evaluate.stats import wilcoxon_p
from sandshape.provenance import provenance

#: Summarised per seed besides the paper's metrics.
EXTRA_METRICS = ("reentries",)


def parse_seeds(text: str) -> list[int]:
    """``"0,1,2"`` -> ``[0, 1, 2]``; ConfigError for anything but distinct integers >= 0."""
    from sandshape.errors import ConfigError

    try:
        seeds = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise ConfigError(f"--seeds must be integers separated by ',', got {text!r}") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds must be distinct integers >= 0, got {text!r}")
    return seeds


def seed_rows(evaluations: list[Evaluation]) -> list[dict]:
    """One row per method: per metric the per-seed means, their mean, std, min and max, and
    the pooled Wilcoxon p-value against the first method."""
    methods = evaluations[0].methods
    first = methods[0]
    rows = []
    for method in methods:
        row: dict = {"method": method, "seeds": [e.config.seed for e in evaluations]}
        for metric in (*REPORTED_METRICS, *EXTRA_METRICS):
            if metric not in evaluations[0].results[method].values:
                continue
            means = np.array([_scored_mean(e.results[method].values, metric) for e in evaluations])
            row[metric] = {
                "per_seed": means.tolist(),
                "mean": float(means.mean()),
                "std": float(means.std(ddof=1)) if means.size > 1 else 0.0,
                "min": float(means.min()),
                "max": float(means.max()),
            }
            if method != first and metric in REPORTED_METRICS:
                pooled = [
                    np.concatenate([e.results[m].values[metric] for e in evaluations])
                    for m in (first, method)
                ]
                # a cost is compared on the pairs where neither method failed
                both = np.concatenate(
                    [
                        scored(e.results[first].values, metric)
                        & scored(e.results[method].values, metric)
                        for e in evaluations
                    ]
                )
                row[metric]["p_wilcoxon_vs_first"] = wilcoxon_p(*(p[both] for p in pooled))
        rows.append(row)
    return rows


def _scored_mean(values: dict[str, np.ndarray], metric: str) -> float:
    """Mean of ``metric`` over the episodes its summary counts (NaN if none)."""
    if metric not in REPORTED_METRICS:
        return float(values[metric].mean())
    chosen = values[metric][scored(values, metric)]
    return float(chosen.mean()) if chosen.size else float("nan")


def render_seed_table(evaluations: list[Evaluation], metrics: tuple[str, ...] = PAPER_METRICS):
    """A rich table: mean over seeds [lowest - highest per-seed mean] of ``metrics`` (the
    paper's, or :func:`~sandshape.evaluate.report.arm_metrics`)."""
    from rich.markup import escape
    from rich.table import Table

    from sandshape.evaluate.harness import display_name
    from sandshape.evaluate.report import REPORTED_LABELS

    first = evaluations[0].results[evaluations[0].methods[0]]
    metrics = tuple(m for m in metrics if m in first.values)
    seeds = ", ".join(str(e.config.seed) for e in evaluations)
    n = evaluations[0].config.episodes
    table = Table(
        title=escape(f"mean over seeds {seeds} ({n} paired episodes each) [per-seed range]")
    )
    table.add_column("Method", overflow="fold")
    for metric in metrics:
        table.add_column(escape(REPORTED_LABELS[metric]), justify="right")
    paper = metrics == PAPER_METRICS
    if paper:
        table.add_column("Re-entries / episode", justify="right")
    for row in seed_rows(evaluations):
        cells = [
            f"{row[m]['mean']:.2f} [{row[m]['min']:.2f}-{row[m]['max']:.2f}]"
            + (f" p={row[m]['p_wilcoxon_vs_first']:.1g}" if "p_wilcoxon_vs_first" in row[m] else "")
            for m in metrics
        ]
        if paper:
            cells.append(f"{row['reentries']['mean']:.2f}" if "reentries" in row else "-")
        table.add_row(escape(display_name(row["method"])), *cells)
    return table


def write_json(evaluations: list[Evaluation], path: Path, intervals: dict | None = None) -> Path:
    """The over-seeds rows, the IQM intervals of the pooled episodes (``intervals``, computed
    when None) and every seed's full report (:func:`report.to_json`)."""
    from sandshape.evaluate.intervals import interval_summary
    from sandshape.evaluate.report import to_json

    data = {
        "provenance": provenance(),
        "seeds": [e.config.seed for e in evaluations],
        "config": asdict(evaluations[0].config) | {"seed": None},
        "over_seeds": seed_rows(evaluations),
        "intervals": intervals or interval_summary(evaluations),
        "per_seed": [to_json(e, intervals=False) for e in evaluations],
    }
    return write_text_atomic(path, json.dumps(data, indent=1) + "\n")


def write_csv(evaluations: list[Evaluation], path: Path) -> Path:
    """One row per (seed, method, episode)."""
    from sandshape.evaluate.harness import family_of_episodes

    keys = list(next(iter(evaluations[0].results.values())).values)
    with atomic_write(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["seed", "method", *keys, "family"])
        for evaluation in evaluations:
            families = family_of_episodes(evaluation)
            for method, result in evaluation.results.items():
                for i in range(len(result.values["episode"])):
                    values = (result.values[k][i].item() for k in keys)
                    writer.writerow([evaluation.config.seed, method, *values, families[i]])
    return real_path(path)
