"""Strategies: every method implements :class:`~sandshape.episodes.strategy.Strategy`."""

from sandshape.episodes.strategy import EpisodeBatch, Strategy
from sandshape.planners.bcpp import BcppConfig, BcppStrategy, CoveragePlan, plan_bcpp
from sandshape.planners.random import RandConfig, RandomStrategy

__all__ = [
    "BcppConfig",
    "BcppStrategy",
    "CoveragePlan",
    "EpisodeBatch",
    "RandConfig",
    "RandomStrategy",
    "Strategy",
    "plan_bcpp",
]
