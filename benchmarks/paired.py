"""Command line shared by the benchmarks that time paired evaluation episodes."""

from __future__ import annotations

import argparse

from sandshape.goals import GoalSet, default_goal_set_path, load_goal_set


def paired_episode_args(description: str) -> tuple[argparse.Namespace, GoalSet]:
    """Parse ``--episodes`` (default 100) and ``--batch-size`` (default 50, episodes per
    simulator batch) and load the shipped test goals the episodes are drawn from."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--batch-size", type=int, default=50)
    args = parser.parse_args()
    return args, load_goal_set(default_goal_set_path("test"))
