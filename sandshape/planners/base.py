"""The strategy protocol, re-exported from :mod:`sandshape.episodes.strategy` where it lives."""

from sandshape.episodes.strategy import EpisodeBatch, Strategy

__all__ = ["EpisodeBatch", "Strategy"]
