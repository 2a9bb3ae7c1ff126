"""Training-seed statistics: several runs of one recipe (one policy per training seed) against
a baseline on the same paired episodes.

One trained network is one draw of its recipe: a p-value over episodes says that this network
beats the baseline, not that the recipe does. Following rliable (Agarwal et al., NeurIPS
2021), each run is a "run" and each paired episode a "task":

- per run: its mean and IQM Height Diff, the ratio of its mean to the baseline's, and the
  Wilcoxon signed-rank p over the paired episodes;
- across runs: the mean of the runs' means with their spread (sample std, min, max), and the
  IQM over all (run, episode) scores with a two-level stratified bootstrap interval: each
  resample draws the episodes of every goal family with replacement and, for every drawn
  episode, the runs with replacement, so the interval carries training-seed variance as well as
  the goals'. The ratio to the baseline is bootstrapped on the same episode draws;
- the run that ships: the median run by mean Height Diff (with an even count, the better of
  the two middle ones), so the shipped file is a typical draw of its recipe, not the luckiest.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sandshape.errors import ConfigError
from sandshape.evaluate.harness import Evaluation, family_of_episodes, pooled_values
from sandshape.evaluate.intervals import (
    CONFIDENCE,
    RESAMPLES,
    _check,
    _percentiles,
    _resample,
    _strata,
    iqm,
    iqm_interval,
)
from sandshape.evaluate.stats import wilcoxon_p

METRIC = "height_diff_mm"


def median_run(means: Sequence[float]) -> int:
    """Index of the median run by mean score (lower is better; of two middle ones the
    better)."""
    order = np.argsort(np.asarray(means, dtype=np.float64), kind="stable")
    return int(order[(len(order) - 1) // 2])


def seed_study(
    evaluations: Sequence[Evaluation],
    baseline: str,
    runs: Sequence[str],
    metric: str = METRIC,
    seed: int = 0,
    resamples: int = RESAMPLES,
    confidence: float = CONFIDENCE,
) -> dict:
    """Per-run and across-run statistics of ``runs`` against ``baseline`` (module docstring).

    Parameters
    ----------
    evaluations : sequence of Evaluation
        One per evaluation seed; each has ``baseline`` and every run among its methods.
    baseline : str
        The baseline's method label (the strongest B-CPP).
    runs : sequence of str
        Method labels of the recipe's runs, one per training seed (at least 2).
    metric : str
        A lower-is-better episode metric [mm for Height Diff].
    seed, resamples, confidence
        Bootstrap seed, size and coverage.

    Returns
    -------
    dict
        ``{"metric", "baseline": {"mean", "iqm"}, "runs": [{"method", "mean", "iqm",
        "ratio", "p_wilcoxon"}, ...], "across_runs": {"mean", "std", "min", "max", "iqm",
        "ratio_iqm", "ratio_mean"}, "median_run", "episodes", "distinct_goals", "resamples",
        "confidence"}``; intervals as ``{"value", "low", "high"}``.
    """
    _check(resamples, confidence)
    if len(runs) < 2:
        raise ConfigError(f"a training-seed study needs at least 2 runs, got {len(runs)}")
    missing = [m for m in (baseline, *runs) if m not in evaluations[0].results]
    if missing:
        raise ConfigError(f"not among the evaluated methods: {', '.join(missing)}")
    families = np.concatenate([family_of_episodes(e) for e in evaluations])
    goals = pooled_values(evaluations, baseline, "goal_index")
    base = pooled_values(evaluations, baseline, metric)
    scores = np.stack([pooled_values(evaluations, run, metric) for run in runs])  # (R, E)
    means = scores.mean(axis=1)
    per_run = [
        {
            "method": run,
            "mean": float(means[k]),
            "iqm": vars(iqm_interval(scores[k], families, seed, resamples, confidence)),
            "ratio": float(means[k] / base.mean()),
            "p_wilcoxon": wilcoxon_p(scores[k], base),
        }
        for k, run in enumerate(runs)
    ]
    rng = np.random.default_rng(seed)
    episodes = np.concatenate([_resample(i, resamples, rng) for i in _strata(families)], axis=1)
    which_run = rng.integers(0, len(runs), size=episodes.shape)
    drawn = scores[which_run, episodes]  # (resamples, E): a run drawn for each drawn episode
    drawn_base = base[episodes]
    pooled = scores.ravel()
    across = {
        "mean": float(means.mean()),
        "std": float(means.std(ddof=1)),
        "min": float(means.min()),
        "max": float(means.max()),
        "iqm": vars(_percentiles(float(iqm(pooled)), iqm(drawn, axis=1), confidence)),
        "ratio_iqm": vars(
            _percentiles(
                float(iqm(pooled) / iqm(base)),
                iqm(drawn, axis=1) / iqm(drawn_base, axis=1),
                confidence,
            )
        ),
        "ratio_mean": vars(
            _percentiles(
                float(means.mean() / base.mean()),
                drawn.mean(axis=1) / drawn_base.mean(axis=1),
                confidence,
            )
        ),
    }
    return {
        "metric": metric,
        "baseline": {
            "method": baseline,
            "mean": float(base.mean()),
            "iqm": vars(iqm_interval(base, families, seed, resamples, confidence)),
        },
        "runs": per_run,
        "across_runs": across,
        "median_run": median_run(means),
        "episodes": int(base.size),
        "distinct_goals": int(np.unique(goals).size),
        "resamples": int(resamples),
        "confidence": float(confidence),
    }
