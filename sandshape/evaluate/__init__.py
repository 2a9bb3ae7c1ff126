"""Evaluation: the paper's metrics, paired episodes for every method, statistics and reports."""

from sandshape.evaluate.harness import EvalConfig, Evaluation, MethodResult, evaluate
from sandshape.evaluate.methods import STRATEGIES, make_strategy, parse_methods

__all__ = [
    "STRATEGIES",
    "EvalConfig",
    "Evaluation",
    "MethodResult",
    "evaluate",
    "make_strategy",
    "parse_methods",
]
