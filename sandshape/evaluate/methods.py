"""Methods by name, re-exported from :mod:`sandshape.episodes.methods` where they live."""

from sandshape.episodes.methods import *  # noqa: F403
from sandshape.episodes.methods import __all__  # noqa: F401
