"""The goal sets shipped with sandshape: ``train`` (training episodes) and ``test`` (evaluation).

Their one source is the ``goals/`` folder at the top of the repository. A wheel carries copies
as package data (``sandshape/data/goals/``, copied there by the build, see ``setup.py``); a
source checkout or an editable install reads the folder itself.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from sandshape.errors import GoalFileError
from sandshape.goals.goal import GoalSet

SPLITS = ("train", "test")


def default_goal_set_path(split: str) -> Path:
    """Path of the shipped goal set of ``split`` ("train" or "test").

    Raises
    ------
    GoalFileError
        If ``split`` is unknown or the file is missing.
    """
    if split not in SPLITS:
        raise GoalFileError(f"goal split must be 'train' or 'test', got {split!r}")
    packaged = resources.files("sandshape").joinpath("data", "goals", f"{split}.npz")
    if isinstance(packaged, Path) and packaged.is_file():
        return packaged
    checkout = Path(__file__).resolve().parents[2] / "goals" / f"{split}.npz"
    if checkout.is_file():
        return checkout
    raise GoalFileError(
        f"shipped goal set {split}.npz is missing (neither package data nor {checkout}); "
        "reinstall sandshape or regenerate it with the command in goals/README.md"
    )


def load_shipped_goals(split: str) -> GoalSet:
    """The shipped goal set of ``split`` ("train" or "test")."""
    from sandshape.goals.io import load_goal_set

    return load_goal_set(default_goal_set_path(split))
