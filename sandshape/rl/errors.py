"""Errors of the learning half, re-exported from :mod:`sandshape.errors` where they live."""

from sandshape.errors import PolicyFileError

__all__ = ["PolicyFileError"]
