"""``--goals``: a goal file, or one of the shipped sets by name (``test``, ``train``,
``validation``).

``validation`` is the part of the shipped training set that training holds out for its
validation episodes (:func:`sandshape.goals.split.split_apart` with the default
``TrainConfig`` fraction: whole groups of near-duplicates, so none is left in training): the
goals on which every default chosen by measurement is chosen (B-CPP's depth rule, MPC's
presets, RL checkpoints), so that the test set is touched only for the reported table.
"""

from __future__ import annotations

from pathlib import Path

from sandshape.goals import GoalSet

#: Names ``--goals`` accepts besides a path.
SHIPPED_NAMES = ("test", "train", "validation")


def validation_goal_set() -> GoalSet:
    """The validation goals: held out of the shipped training set as training holds them out."""
    from sandshape.goals import load_shipped_goals
    from sandshape.goals.split import split_apart
    from sandshape.rl.config import TrainConfig

    return split_apart(load_shipped_goals("train"), TrainConfig().val_fraction)[1]


def goal_file(choice: str | Path | None, default: str = "test") -> Path:
    """The file behind ``--goals``: a shipped set's file for a name (``validation``: the
    training set it is held out of), else the path itself."""
    from sandshape.goals import default_goal_set_path

    text = default if choice is None else str(choice)
    if text in SHIPPED_NAMES:
        return default_goal_set_path("train" if text == "validation" else text)
    return Path(text)


def load_goals(choice: str | Path | None, default: str = "test") -> tuple[GoalSet, str]:
    """``(goals, description)`` for ``--goals``: a path or a shipped set's name."""
    from sandshape.goals import load_goal_set

    text = default if choice is None else str(choice)
    if text == "validation":
        goals = validation_goal_set()
        return goals, f"validation ({len(goals)} goals held out of the training set)"
    return load_goal_set(goal_file(text)), text
