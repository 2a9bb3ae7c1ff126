"""Methods by name, re-exported from :mod:`sandshape.episodes.methods` where they live."""

from sandshape.episodes.methods import (
    METHODS,
    MethodSpec,
    check_methods,
    make_strategy,
    method_names,
    parse_methods,
    register_method,
    strategy_class,
)

__all__ = [
    "METHODS",
    "MethodSpec",
    "check_methods",
    "make_strategy",
    "method_names",
    "parse_methods",
    "register_method",
    "strategy_class",
]
