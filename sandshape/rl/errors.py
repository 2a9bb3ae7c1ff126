"""Errors of the learning half."""

from sandshape.errors import SandshapeError


class PolicyFileError(SandshapeError, ValueError):
    """A policy file is missing, corrupt, truncated, foreign or does not match its header."""
