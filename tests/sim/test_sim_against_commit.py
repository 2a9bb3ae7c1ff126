"""benchmarks/sim_against_commit.py: the simulator extracted from git runs beside today's."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "sim_against_commit.py"


def _has_history() -> bool:
    if shutil.which("git") is None:
        return False
    probe = subprocess.run(["git", "cat-file", "-e", "HEAD:sandshape/sim/kernels.py"], cwd=ROOT,
                           capture_output=True)  # fmt: skip
    return probe.returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not _has_history(), reason="needs git and the project's history")
def test_commit_simulator_runs_beside_todays_and_agrees_to_the_bit():
    # HEAD's kernels are today's unless the tree changed them: either way the extracted copy
    # must import, compile and run the same walks; v2 keeps the run short
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--commit", "HEAD", "--model", "v2", "--episodes-b1", "1",
         "--episodes-b256", "1", "--repeats", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert re.fullmatch(r"ratio_b1=\d+\.\d\d ratio_b256=\d+\.\d\d", lines[-1])
    rows = [line for line in lines if line.startswith("v2 B=")]
    assert len(rows) == 2
    kernels_changed = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", "sandshape/sim"],
                                     cwd=ROOT).returncode  # fmt: skip
    if kernels_changed == 0:
        assert all("the same to the bit" in row for row in rows)
