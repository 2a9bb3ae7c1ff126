"""Frozen dataclass configs from ``key=value`` strings, as typed on the command line."""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Sequence
from typing import Any, Literal, TypeVar, Union

from sandshape.errors import ConfigError

C = TypeVar("C")

_TRUE, _FALSE = {"true", "yes", "on", "1"}, {"false", "no", "off", "0"}
_NONE = {"none", "null"}


def convert_option(text: str, annotation: Any, where: str) -> Any:
    """``text`` as a value of ``annotation`` (bool, int, float, str, Enum, Literal, optional).

    Raises
    ------
    ConfigError
        Naming ``where`` (e.g. "option tool_depth of method 'bcpp'") and what it accepts.
    """
    origin = typing.get_origin(annotation)
    if origin in (Union, types.UnionType):
        members = [arg for arg in typing.get_args(annotation) if arg is not type(None)]
        if len(members) < len(typing.get_args(annotation)) and text.strip().lower() in _NONE:
            return None
        errors = []
        for member in members:
            try:
                return convert_option(text, member, where)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if len(errors) == 1 else f"{where}: cannot read {text!r}")
    if origin is Literal:
        choices = typing.get_args(annotation)
        for choice in choices:
            if str(choice).lower() == text.strip().lower():
                return choice
        raise ConfigError(f"{where} must be one of {', '.join(map(str, choices))}; got {text!r}")
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        for member in annotation:
            if text.strip().lower() in (str(member.value).lower(), member.name.lower()):
                return member
        choices = ", ".join(str(m.value) for m in annotation)
        raise ConfigError(f"{where} must be one of {choices}; got {text!r}")
    if annotation is bool:
        word = text.strip().lower()
        if word in _TRUE | _FALSE:
            return word in _TRUE
        raise ConfigError(f"{where} must be true or false, got {text!r}")
    if annotation is int:
        try:
            return int(text.strip())
        except ValueError:
            raise ConfigError(f"{where} must be an integer, got {text!r}") from None
    if annotation is float:
        try:
            value = float(text.strip())
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ConfigError(f"{where} must be a finite number, got {text!r}")
        return value
    if annotation is str:
        return text
    raise ConfigError(f"{where} cannot be set from text (type {annotation!r})")


def config_from_options(config_class: type[C], options: Sequence[tuple[str, str]], owner: str) -> C:
    """Build ``config_class`` from ``(key, value)`` strings, converting to the field types.

    Parameters
    ----------
    config_class : type
        A dataclass whose fields all have defaults.
    options : sequence of (str, str)
        Field names (case-insensitive) and their values as text.
    owner : str
        Who the options belong to, for error messages (e.g. "method 'bcpp'").

    Raises
    ------
    ConfigError
        For an unknown option, an option given twice, or a value of the wrong type.
    """
    fields = {f.name: f for f in dataclasses.fields(config_class) if f.init}  # type: ignore[arg-type]
    hints = typing.get_type_hints(config_class)
    values: dict[str, Any] = {}
    for key, text in options:
        name = key.strip().lower()
        if name not in fields:
            known = ", ".join(fields) or "none"
            raise ConfigError(f"unknown option {key!r} of {owner}; options: {known}")
        if name in values:
            raise ConfigError(f"option {name!r} of {owner} given twice")
        values[name] = convert_option(text, hints[name], f"option {name} of {owner}")
    try:
        return config_class(**values)
    except ConfigError as err:
        raise ConfigError(f"{owner}: {err}") from None
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{owner}: {err}") from None
