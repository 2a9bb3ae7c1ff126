"""Typer commands. Each module parses flags, calls the library and prints; no logic lives here."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TypeVar

import typer

from sandshape.errors import SandshapeError

F = TypeVar("F", bound=Callable)


def user_errors(command: F) -> F:
    """Turn a user-facing error into one line on stderr and exit code 1, never a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (SandshapeError, FileNotFoundError, IsADirectoryError, PermissionError) as err:
            typer.echo(f"error: {err}", err=True)
            raise typer.Exit(code=1) from None

    return wrapper  # type: ignore[return-value]
