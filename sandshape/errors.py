"""Errors meant for users: the CLI prints them as one line and exits non-zero."""


class SandshapeError(Exception):
    """Base class of every error sandshape reports to its users."""


class GoalFileError(SandshapeError, ValueError):
    """A goal file is missing, malformed, or describes an impossible goal."""


class ConfigError(SandshapeError, ValueError):
    """A configuration value or command-line parameter is impossible."""


class OutputError(SandshapeError, OSError):
    """An output cannot be written where asked (collision, bad folder, full disk, ...)."""


class Terminated(KeyboardInterrupt):
    """SIGTERM raised as an exception, so that it unwinds and cleans up as Ctrl-C does."""


def raise_terminated(signum, frame) -> None:
    """A SIGTERM handler: raise :class:`Terminated` in the main thread."""
    raise Terminated
