"""What made a result file: the package version, the checkout's commit and the command."""

from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path


def git_revision() -> str:
    """The sandshape checkout's commit (with ``-dirty`` for local changes), or "unknown"
    (an installed wheel, or no git)."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


def command_line() -> str:
    """This process's command as a user would type it (``sandshape ...`` for the CLI)."""
    args = sys.argv[1:]
    program = "sandshape" if Path(sys.argv[0]).name in ("sandshape", "__main__.py") else sys.argv[0]
    return shlex.join([program, *args])


def provenance() -> dict[str, str]:
    """``{"sandshape": version, "git_revision": ..., "command": ...}`` for a result file."""
    from sandshape import __version__

    return {"sandshape": __version__, "git_revision": git_revision(), "command": command_line()}
