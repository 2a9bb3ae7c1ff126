"""Build step that pyproject.toml cannot express: ship the top-level ``goals/*.npz`` in the wheel.

The goal sets have one home, ``goals/`` at the repository root, where users find and regenerate
them. ``build_py`` copies them into the built package as ``sandshape/data/goals/*.npz`` (package
data, read with ``importlib.resources``); a source checkout or editable install reads
``goals/`` directly (see ``sandshape/goals/shipped.py``). Everything else is in pyproject.toml.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

GOALS = Path(__file__).resolve().parent / "goals"


class BuildPyWithGoals(build_py):
    """``build_py`` that also copies the shipped goal sets into the package."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads goals/ in place
            return
        files = sorted(GOALS.glob("*.npz"))
        if not files:
            raise SystemExit(f"no goal sets in {GOALS}; regenerate them (goals/README.md)")
        target = Path(self.build_lib) / "sandshape" / "data" / "goals"
        target.mkdir(parents=True, exist_ok=True)
        for path in files:
            shutil.copyfile(path, target / path.name)


setup(cmdclass={"build_py": BuildPyWithGoals})
