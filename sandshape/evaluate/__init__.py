"""Evaluation: the paper's metrics, paired episodes for every method, statistics and reports."""

from sandshape.episodes.methods import (
    METHODS,
    MethodSpec,
    make_strategy,
    method_names,
    parse_methods,
    register_method,
)
from sandshape.evaluate.harness import EvalConfig, Evaluation, MethodResult, evaluate

__all__ = [
    "METHODS",
    "EvalConfig",
    "Evaluation",
    "MethodResult",
    "MethodSpec",
    "evaluate",
    "make_strategy",
    "method_names",
    "parse_methods",
    "register_method",
]
