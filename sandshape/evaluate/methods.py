"""The methods the harness knows by name."""

from __future__ import annotations

from collections.abc import Callable

from sandshape.errors import ConfigError
from sandshape.planners import BcppStrategy, RandomStrategy, Strategy


def _rl() -> Strategy:
    from sandshape.rl.strategy import RlStrategy  # torch loads only when 'rl' is asked for

    return RlStrategy()


STRATEGIES: dict[str, Callable[[], Strategy]] = {
    "bcpp": BcppStrategy,
    "rand": RandomStrategy,
    "rl": _rl,
}
"""Method name -> factory of a fresh strategy."""

PENDING: dict[str, str] = {}


def parse_methods(text: str) -> list[str]:
    """Comma-separated method names, validated; raises ConfigError on an unknown one."""
    names = [name.strip().lower() for name in text.split(",") if name.strip()]
    if not names:
        raise ConfigError("no method given; choose from " + ", ".join(STRATEGIES))
    for name in names:
        if name in PENDING:
            raise ConfigError(PENDING[name])
        if name not in STRATEGIES:
            raise ConfigError(f"unknown method {name!r}; choose from " + ", ".join(STRATEGIES))
    if len(set(names)) != len(names):
        raise ConfigError(f"method listed twice in {text!r}")
    return names


def make_strategy(name: str) -> Strategy:
    """A fresh strategy for method ``name``."""
    parse_methods(name)
    return STRATEGIES[name]()
