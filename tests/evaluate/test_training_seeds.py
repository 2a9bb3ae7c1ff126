"""Training-seed statistics: per-run and across-run figures on hand-made scores."""

import numpy as np
import pytest

from sandshape.errors import ConfigError
from sandshape.evaluate.chunks import MethodResult
from sandshape.evaluate.harness import Evaluation
from sandshape.evaluate.training_seeds import median_run, seed_study


def _evaluation(scores: dict[str, np.ndarray], families: list[str]) -> Evaluation:
    n = len(families)
    results = {
        m: MethodResult(
            m,
            {"episode": np.arange(n), "goal_index": np.arange(n), "height_diff_mm": np.asarray(v)},
        )
        for m, v in scores.items()
    }
    return Evaluation(list(scores), results, None, np.asarray(families), 0.0)


def test_per_run_and_across_run_figures_hand_computed():
    families = ["a", "a", "b", "b"]
    base = np.array([2.0, 2.0, 4.0, 4.0])  # mean 3
    runs = {"r0": base * 0.5, "r1": base * 0.8, "r2": base * 0.6}  # means 1.5, 2.4, 1.8
    study = seed_study([_evaluation({"bcpp": base, **runs}, families)], "bcpp", list(runs))
    assert [r["mean"] for r in study["runs"]] == pytest.approx([1.5, 2.4, 1.8])
    assert [r["ratio"] for r in study["runs"]] == pytest.approx([0.5, 0.8, 0.6])
    across = study["across_runs"]
    assert across["mean"] == pytest.approx(1.9)
    assert across["std"] == pytest.approx(np.std([1.5, 2.4, 1.8], ddof=1))
    assert (across["min"], across["max"]) == pytest.approx((1.5, 2.4))
    assert across["ratio_mean"]["value"] == pytest.approx(1.9 / 3)
    # every run is better than the baseline on every episode: the whole interval is below 1
    assert across["ratio_iqm"]["high"] < 1.0
    assert across["iqm"]["low"] <= across["iqm"]["value"] <= across["iqm"]["high"]
    assert study["median_run"] == 2  # r2's 1.8 lies between 1.5 and 2.4
    assert study["episodes"] == 4 and study["distinct_goals"] == 4


def test_the_interval_widens_with_training_seed_spread():
    rng = np.random.default_rng(0)
    families = ["a"] * 50 + ["b"] * 50
    base = rng.uniform(2, 4, size=100)
    alike = {f"r{k}": base * 0.7 + rng.normal(0, 0.01, 100) for k in range(3)}
    spread = {f"r{k}": base * s for k, s in enumerate((0.4, 0.7, 1.0))}
    width = {}
    for name, runs in (("alike", alike), ("spread", spread)):
        study = seed_study([_evaluation({"bcpp": base, **runs}, families)], "bcpp", list(runs))
        iv = study["across_runs"]["ratio_iqm"]
        width[name] = iv["high"] - iv["low"]
    assert width["spread"] > 5 * width["alike"]


def test_median_run_and_refusals():
    assert median_run([3.0, 1.0, 2.0]) == 2
    assert median_run([4.0, 1.0, 3.0, 2.0]) == 3  # the better of the middle two (2.0)
    ev = _evaluation({"bcpp": np.ones(4), "r0": np.ones(4)}, ["a"] * 4)
    with pytest.raises(ConfigError, match="at least 2 runs"):
        seed_study([ev], "bcpp", ["r0"])
    with pytest.raises(ConfigError, match="not among the evaluated methods: r1"):
        seed_study([ev], "bcpp", ["r0", "r1"])
