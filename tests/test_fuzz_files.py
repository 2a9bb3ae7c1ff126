"""Fuzzing every file format the commands read, from a seeded corpus of damaged files.

Each format starts from a good file the command accepts; the corpus damages it in ways that
can never leave it valid: cut at a random length (every proper prefix of these formats is
incomplete), a byte that is not UTF-8 written into its header, random garbage, and an empty
file. Every case must end the command with exit 1 and one ``error:`` line, no traceback, and
nothing written. The corpus is drawn from fixed seeds, so a failure names a reproducible case.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from sandshape.cli import app

runner = CliRunner()

#: Damaged copies per good file (plus the empty file and garbage).
CUTS, HEADER_BYTES, GARBAGE = 6, 4, 2


def corpus(good: bytes, header: int, seed: int, whole: int | None = None):
    """Damaged versions of ``good`` whose header is its first ``header`` bytes; cuts shorter
    than ``whole`` bytes (default: the file's length; 0: no cuts)."""
    rng = np.random.default_rng(seed)
    cases: list[tuple[str, bytes]] = [("empty", b"")]
    whole = len(good) if whole is None else whole
    for length in sorted(rng.integers(1, whole, CUTS)) if whole > 1 else []:
        cases.append((f"cut at {length}", good[:length]))
    for offset in rng.integers(0, min(header, len(good)), HEADER_BYTES):
        cases.append((f"0xff at {offset}", good[:offset] + b"\xff" + good[offset + 1 :]))
    for k in range(GARBAGE):
        size = int(rng.integers(1, 4096))
        cases.append((f"garbage {k}", rng.integers(0, 256, size, dtype=np.uint8).tobytes()))
    return cases


def run_corpus(target: Path, good: bytes, header: int, seed: int, args: list[str], out: Path,
               whole: int | None = None):  # fmt: skip
    """Write each damaged file at ``target``, run ``args``: one error line, nothing written."""
    folder = out.parent
    for name, data in corpus(good, header, seed, whole):
        target.write_bytes(data)
        before = sorted(p.name for p in folder.iterdir())
        result = runner.invoke(app, args)
        where = f"{target.name}, {name}: {result.output}"
        assert result.exit_code == 1, where
        errors = [ln for ln in result.output.splitlines() if ln.startswith("error: ")]
        assert len(errors) == 1, where
        assert "Traceback" not in result.output, where
        assert isinstance(result.exception, SystemExit), (where, repr(result.exception))
        assert sorted(p.name for p in folder.iterdir()) == before, where  # nothing written
        assert not out.exists(), where
    target.write_bytes(good)


def _npy_header_length(data: bytes) -> int:
    return 10 + int.from_bytes(data[8:10], "little")


# -- goal files ---------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".npy", ".npz", ".txt"])
def test_damaged_goal_files(tmp_path, suffix, small_goals):
    from sandshape.goals import save_goal, save_goal_set

    goal = tmp_path / f"goal{suffix}"
    if suffix == ".npz":
        save_goal_set(small_goals, goal)
        header = 512  # the zip's first local header and the first member's .npy header
    elif suffix == ".npy":
        save_goal(small_goals[0], goal)
        header = _npy_header_length(goal.read_bytes())
    else:
        save_goal(small_goals[0], goal)
        header = 200
    good = goal.read_bytes()
    out = tmp_path / "out" / "plan.json"
    out.parent.mkdir()
    assert runner.invoke(app, ["goals", "check", str(goal)]).exit_code in (0, 3)
    # a text matrix cut at a line's end is a smaller, valid matrix: text gets no cuts
    whole = 0 if suffix == ".txt" else None
    run_corpus(goal, good, header, 1, ["plan", str(goal), "--out", str(out)], out, whole)


# -- depth images -------------------------------------------------------------------------------


@pytest.fixture()
def camera_files(tmp_path):
    intr, extr = tmp_path / "intrinsics.json", tmp_path / "extrinsics.json"
    intr.write_text(json.dumps({"width": 16, "height": 12, "fx": 14, "fy": 14, "cx": 8, "cy": 6}))
    extr.write_text(
        json.dumps({"position": [0.16, 0.16, 0.6], "rotation": [[1, 0, 0], [0, -1, 0], [0, 0, -1]]})
    )
    return intr, extr


@pytest.mark.parametrize("suffix", [".npy", ".png"])
def test_damaged_depth_images(tmp_path, suffix, camera_files):
    from sandshape.perception.io import write_depth_png

    depth = tmp_path / f"depth{suffix}"
    image = np.full((12, 16), 0.54)
    if suffix == ".npy":
        np.save(depth, image)
        header = _npy_header_length(depth.read_bytes())
    else:
        write_depth_png(depth, image)
        header = 33  # signature and IHDR
    out = tmp_path / "out" / "h.npy"
    out.parent.mkdir()
    intr, extr = camera_files
    args = ["perceive", str(depth), "--intrinsics", str(intr), "--extrinsics", str(extr),
            "--out", str(out)]  # fmt: skip
    good = depth.read_bytes()
    # a PNG whose image data are whole reads without its 12-byte IEND trailer
    run_corpus(depth, good, header, 2, args, out, len(good) - 12 if suffix == ".png" else None)


# -- policy files -------------------------------------------------------------------------------


def test_damaged_policy_files(tmp_path, small_policy):
    policy = tmp_path / "p.safetensors"
    policy.write_bytes(small_policy[0].read_bytes())
    good = policy.read_bytes()
    header = 8 + int.from_bytes(good[:8], "little")  # length prefix and JSON header
    out = tmp_path / "out" / "r.json"
    out.parent.mkdir()
    args = ["evaluate", "--method", f"rl:{policy}", "--episodes", "1", "--no-progress",
            "--json", str(out)]  # fmt: skip
    run_corpus(policy, good, header, 3, args, out)


# -- checkpoints --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["config.json", "checkpoint.json", "replay.npz"])
def test_damaged_checkpoint_files(tmp_path, name):
    from sandshape.rl.config import variant_config

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(
        json.dumps(variant_config("fast", steps=200, envs=2, demos=0).to_dict())
    )
    meta = {"history": [], "reference": {}, "best": {"height_diff_mm": 1.0}, "wall_time_s": 1.0,
            "demonstrations": {}, "num_timesteps": 10, "n_updates": 5}  # fmt: skip
    (run / "checkpoint.json").write_text(json.dumps(meta))
    rows = {"actions": np.zeros((4, 2, 3)), "rewards": np.zeros((4, 2))}
    np.savez(run / "replay.npz", **{"obs.ee_pos": np.zeros((4, 2, 3)), **rows,
             "dones": np.zeros((4, 2)), "timeouts": np.zeros((4, 2)),
             "labels": np.zeros((0, 2, 3)), "counters": np.array([4, 0, 0])})  # fmt: skip
    target = run / name
    good = target.read_bytes()
    header = 512 if name.endswith(".npz") else len(good)
    # "out": a file the command must not create (resuming writes only into the run folder)
    run_corpus(target, good, header, 4, ["train", "--resume", str(run), "--no-progress"],
               run / "policy.safetensors")  # fmt: skip
