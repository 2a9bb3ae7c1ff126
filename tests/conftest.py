"""Shared fixtures: small goal sets generated on the fly (fast, independent of shipped files)."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.goals import GoalSet, generate_goal_set


@pytest.fixture(scope="session")
def small_goals() -> GoalSet:
    """Three goals of each generated family but fresco (which needs meshes or is slower)."""
    parts = [
        generate_goal_set(family, 3, seed=7, split="test")
        for family in ("rectangle", "l", "polygon")
    ]
    return GoalSet.from_goals([goal for part in parts for goal in part])


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def small_policy(tmp_path_factory):
    """``(path, actor)``: a freshly built TQC policy file (compact encoder, 32 x 32 heads)."""
    from sandshape.env.config import EnvConfig, RewardConfig
    from sandshape.rl.config import encoder_spec
    from sandshape.rl.policy_file import PolicySpec, build_actor, save_policy

    spec = PolicySpec(
        "tqc",
        encoder_spec("compact"),
        (32, 32),
        EnvConfig(reward=RewardConfig(shaping="progressive", movement=False)),
    )
    actor = build_actor(spec)
    path = save_policy(tmp_path_factory.mktemp("policy") / "good.safetensors", actor, spec, {})
    return path, actor


@pytest.fixture()
def cpu_hog():
    """Every core kept busy by other processes, as on a loaded CI machine."""
    import os
    import subprocess
    import sys

    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"])
        for _ in range(os.cpu_count() or 2)
    ]
    yield
    for hog in hogs:
        hog.kill()
        hog.wait()
