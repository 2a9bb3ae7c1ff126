"""The one table of goal families: name, generator and the stable code that seeds its goals.

Goal ``i`` of a family in a set generated with ``seed`` comes from
``SeedSequence([seed, family.seed_code, i])``. The code belongs to the family, not to its place
in the table, so adding a family never changes another family's goals. The four built-in
families keep the codes 0-3 they have always had (the shipped goal files depend on them); a
family added later gets the CRC-32 of its name unless it names a code.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from sandshape.errors import ConfigError
from sandshape.registry import load_entry_point


@dataclass(frozen=True)
class Family:
    """One goal family.

    Attributes
    ----------
    name : str
        Its name in goal files and reports (any length).
    generator : str or None
        ``"module:function"`` drawing ``(rng, sand_config, split) -> (heights, params)``, one
        raw shape (made viable and checked by the caller); None for goals that are loaded, not
        generated ("user").
    code : int or None
        Seed code; None: the CRC-32 of ``name``.
    from_mesh : str or None
        ``"module:function"`` building a goal from a mesh file,
        ``(mesh, sand_config, rng=, seed=) -> Goal``, for families that can (fresco).
    """

    name: str
    generator: str | None = None
    code: int | None = None
    from_mesh: str | None = None

    @property
    def seed_code(self) -> int:
        """The family's entry in every goal seed (never its position in the table)."""
        return zlib.crc32(self.name.encode()) if self.code is None else int(self.code)

    @property
    def generated(self) -> bool:
        return self.generator is not None

    def draw_function(self) -> Callable[..., Any]:
        """The generator function (imported on first use)."""
        if self.generator is None:
            raise ConfigError(f"goal family {self.name!r} is not generated")
        return load_entry_point(self.generator)

    def mesh_function(self) -> Callable[..., Any]:
        """The mesh-to-goal function (imported on first use)."""
        if self.from_mesh is None:
            raise ConfigError(f"goal family {self.name!r} is not made from meshes")
        return load_entry_point(self.from_mesh)


_TABLE: dict[str, Family] = {
    family.name: family
    for family in (
        Family("rectangle", "sandshape.goals.shapes:_rectangle", 0),
        Family("l", "sandshape.goals.shapes:_l_shape", 1),
        Family("polygon", "sandshape.goals.shapes:_polygon", 2),
        Family(
            "fresco",
            "sandshape.goals.shapes:_fresco",
            3,
            from_mesh="sandshape.goals.fresco:fragment_goal_from_mesh",
        ),
        Family("user"),  # a goal loaded from a plain height map
    )
}


def register_family(
    name: str, generator: str | None, *, code: int | None = None, overwrite: bool = False
) -> Family:
    """Add family ``name`` with ``generator`` (``"module:function"``); returns its entry.

    Raises
    ------
    ConfigError
        For an empty name, a name already taken, or a seed code another family uses.
    """
    name = str(name).strip()
    if not name or not name.isprintable():
        raise ConfigError(f"goal family name must be printable text, got {name!r}")
    family = Family(name, generator, code)
    if name in _TABLE and not overwrite:
        raise ConfigError(f"goal family {name!r} is already registered")
    clash = [f.name for f in _TABLE.values() if f.seed_code == family.seed_code and f.name != name]
    if clash:
        raise ConfigError(f"goal family {name!r} would share its seed code with {clash[0]!r}")
    _TABLE[name] = family
    return family


def unregister_family(name: str) -> None:
    """Remove family ``name`` (KeyError if it is not registered)."""
    del _TABLE[name]


def family(name: str) -> Family:
    """The entry of ``name``; ConfigError naming the choices when it is unknown."""
    if name not in _TABLE:
        raise ConfigError(f"unknown goal family {name!r}; expected one of {family_names()}")
    return _TABLE[name]


def family_names() -> tuple[str, ...]:
    """Every family, in table order."""
    return tuple(_TABLE)


def generated_families() -> tuple[str, ...]:
    """The families that have a generator, in table order (what "all" generates)."""
    return tuple(name for name, f in _TABLE.items() if f.generated)


def family_dtype(families: Sequence[str]) -> str:
    """The unicode dtype that holds every name of ``families`` whole: at least 9 characters
    (the longest built-in name, so files of built-in families keep their bytes)."""
    return f"<U{max([9, *(len(str(f)) for f in families)])}"
