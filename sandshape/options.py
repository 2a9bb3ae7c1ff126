"""Frozen dataclass configs from ``key=value`` strings, as typed on the command line.

A nested dataclass field is set with a dotted key (``noise.dropout=0.05``); an optional nested
one (``noise: NoiseConfig | None``) is switched on with its defaults by ``noise=on`` and off by
``noise=off``.
"""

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


def split_option(item: str, text: str) -> tuple[str, str]:
    """``"key=value"`` (an item of ``text``) as ``(key, value)``, both stripped."""
    key, _, value = item.partition("=")
    if not key.strip():
        raise ConfigError(f"option {item!r} in {text!r} has no name (write key=value)")
    return key.strip(), value.strip()


def split_kind(text: str) -> tuple[str, tuple[tuple[str, str], ...]]:
    """``"name"`` or ``"name:key=value,key=value"`` as ``(name, options)``.

    Raises
    ------
    ConfigError
        For an option that is not ``key=value``.
    """
    name, _, rest = str(text).partition(":")
    options = []
    for item in filter(None, (part.strip() for part in rest.split(","))):
        if "=" not in item:
            raise ConfigError(f"option {item!r} in {text!r} is not key=value")
        options.append(split_option(item, text))
    return name.strip(), tuple(options)


def _dataclass_of(annotation: Any) -> tuple[type | None, bool]:
    """The dataclass in ``annotation`` (``X`` or ``X | None``) and whether None is allowed."""
    if dataclasses.is_dataclass(annotation):
        return annotation, False
    if typing.get_origin(annotation) in (Union, types.UnionType):
        args = typing.get_args(annotation)
        members = [a for a in args if a is not type(None)]
        if len(members) == 1 and dataclasses.is_dataclass(members[0]):
            return members[0], len(members) < len(args)
    return None, False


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
    nested: dict[str, list[tuple[str, str]]] = {}
    for key, text in options:
        name, dot, inner = key.strip().lower().partition(".")
        if name not in fields:
            known = ", ".join(fields) or "none"
            raise ConfigError(f"unknown option {key!r} of {owner}; options: {known}")
        inner_class, optional = _dataclass_of(hints[name])
        if dot:  # a field of a nested dataclass
            if inner_class is None:
                raise ConfigError(f"option {name!r} of {owner} has no fields ({key!r})")
            nested.setdefault(name, []).append((inner, text))
            continue
        if name in values:
            raise ConfigError(f"option {name!r} of {owner} given twice")
        if inner_class is not None:  # on: its defaults; off (when optional): None
            on = convert_option(text, bool, f"option {name} of {owner}")
            if not on and not optional:
                raise ConfigError(f"option {name} of {owner} cannot be switched off")
            values[name] = inner_class() if on else None
            continue
        values[name] = convert_option(text, hints[name], f"option {name} of {owner}")
    for name, inner_options in nested.items():
        if name in values and values[name] is None:
            raise ConfigError(f"option {name} of {owner} is off but {name}.* options are given")
        inner_class, _ = _dataclass_of(hints[name])
        base = values.get(name)
        if base is None:
            default = fields[name].default
            factory = fields[name].default_factory
            base = factory() if factory is not dataclasses.MISSING else default
        if base is None or base is dataclasses.MISSING:
            base = inner_class()
        built = config_from_options(type(base), inner_options, f"{owner} ({name})")
        given = {key.partition(".")[0] for key, _ in inner_options}
        values[name] = dataclasses.replace(base, **{k: getattr(built, k) for k in given})
    try:
        return config_class(**values)
    except ConfigError as err:
        raise ConfigError(f"{owner}: {err}") from None
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{owner}: {err}") from None


def kind_config(cls: type, options: Sequence[tuple[str, str]], owner: str) -> Any:
    """The typed settings of a registered kind ``cls`` from its options: an instance of its
    ``config_class``, or None for a class that declares none (then no option is allowed)."""
    config_class = getattr(cls, "config_class", None)
    if config_class is None:
        if options:
            raise ConfigError(f"{owner} takes no options, got {', '.join(k for k, _ in options)}")
        return None
    return config_from_options(config_class, options, owner)
