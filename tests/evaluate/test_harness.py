import json

import numpy as np
import pytest

from sandshape.errors import ConfigError
from sandshape.evaluate import EvalConfig, evaluate, parse_methods
from sandshape.evaluate.report import to_json
from sandshape.evaluate.stats import mann_whitney_p, significance_stars


def _comparable(evaluation) -> str:
    data = to_json(evaluation)
    data.pop("timing")
    data["config"].pop("batch_size")
    data["config"].pop("workers")
    return json.dumps(data, sort_keys=True)


def test_same_seed_same_json(small_goals):
    config = EvalConfig(episodes=6, seed=3, batch_size=4)
    first = evaluate("bcpp,rand", small_goals, config)
    again = evaluate("bcpp,rand", small_goals, config)
    assert _comparable(first) == _comparable(again)
    other = evaluate("bcpp,rand", small_goals, EvalConfig(episodes=6, seed=4, batch_size=4))
    assert _comparable(other) != _comparable(first)


def test_batching_and_workers_do_not_change_results(small_goals):
    serial = evaluate("bcpp,rand", small_goals, EvalConfig(episodes=6, seed=1, batch_size=6))
    small_batches = evaluate("bcpp,rand", small_goals, EvalConfig(episodes=6, seed=1, batch_size=2))
    parallel = evaluate(
        "bcpp,rand", small_goals, EvalConfig(episodes=6, seed=1, batch_size=6, workers=2)
    )
    assert _comparable(serial) == _comparable(small_batches) == _comparable(parallel)


def test_episodes_are_paired_across_methods(small_goals):
    evaluation = evaluate(["rand", "bcpp"], small_goals, EvalConfig(episodes=5, seed=2))
    rand, bcpp = (evaluation.results[m].values for m in ("rand", "bcpp"))
    np.testing.assert_array_equal(rand["goal_index"], bcpp["goal_index"])
    np.testing.assert_array_equal(rand["episode"], np.arange(5))
    assert (rand["steps"] == 40).all()


def test_unknown_and_pending_methods_are_rejected():
    with pytest.raises(ConfigError, match="unknown method 'mpc'"):
        parse_methods("bcpp,mpc")
    assert parse_methods("bcpp,rand,rl") == ["bcpp", "rand", "rl"]  # rl ships a policy
    with pytest.raises(ConfigError, match="twice"):
        parse_methods("rand,rand")
    with pytest.raises(ConfigError):
        EvalConfig(episodes=0)


def test_mann_whitney_and_stars():
    a = np.arange(30.0)
    assert mann_whitney_p(a, a + 100) < 0.001
    assert significance_stars(0.0005) == "***"
    assert significance_stars(0.005) == "**"
    assert significance_stars(0.5) == ""
    assert mann_whitney_p(np.ones(5), np.ones(5)) == 1.0
