"""How close the reconstructed height map H^R comes to the simulator's heights H^P.

Scenes (each a batch of boxes, the default camera and reconstruction):

* ``flat bed``: untouched sand at h0;
* one row per goal family: the sand shaped exactly like each of the first ``--per-family``
  shipped test goals (the state a perfect episode ends in), no tool in view;
* ``mid-episode (B-CPP)``: the sand and the tool halfway through B-CPP's plan on the same goals,
  the tool standing in its trench and occluding the sand behind it.

Each scene is measured without and with camera noise (``NoiseConfig()``: depth noise
0.003 z^2, 2 % dropout, flying pixels at depth edges), seeded per box. Errors are |H^R - H^P|
in mm: mean and max over the goal area (cells of the goal mask) and over the whole box;
"unseen" is the share of cells without a depth point (filled by the fill rule, default the
constant h0), over the whole box.

Usage: ``python benchmarks/perception_accuracy.py [--per-family N] [--markdown]``. The last line
is ``flat_max_mm=<x> goals_mean_mm=<y> mid_mean_mm=<z>`` (noise-free, whole box).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from rich.console import Console
from rich.table import Table

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.episodes.strategy import EpisodeBatch
from sandshape.goals import default_goal_set_path, goal_mask, load_goal_set
from sandshape.perception import (
    Fill,
    NoiseConfig,
    PerceptionConfig,
    ReconstructedHeights,
)
from sandshape.planners.bcpp import BcppStrategy


@dataclass(frozen=True)
class WithPerception:
    """An env config carrying perception settings (the env will have such a field)."""

    sand: object
    perception: PerceptionConfig


@dataclass
class Scene:
    name: str
    heights: np.ndarray  # (B, H, W) [m]
    tool: np.ndarray  # (B, 3) [m], NaN: no tool in view
    goal_mask: np.ndarray  # (B, H, W) bool


class FrozenSim:
    """The part of ``SandSim`` a height source reads, for a recorded state."""

    def __init__(self, config, heights, tool):
        self.config, self.heights, self.tool_pos = config, heights, tool


def mid_episode(config: EnvConfig, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Heights, tool positions halfway through B-CPP's plans, and the share in the sand."""
    batch = goals.shape[0]
    masks = goal_mask(goals, config.sand.h0)
    rngs = tuple(np.random.default_rng([0, k]) for k in range(batch))
    start = np.tile([0.16, 0.16, config.sand.h0 + 0.03], (batch, 1))
    episodes = EpisodeBatch(goals, masks, start, config, rngs)
    strategy = BcppStrategy()
    episodes = episodes.with_start(strategy.start_positions(episodes))
    core = ShapingCore(config, batch)
    obs = core.reset(goals, episodes.ee_start)
    strategy.reset(episodes, obs)
    half = np.maximum(np.asarray(strategy.horizon) // 2, 1)
    heights = np.empty_like(goals)
    tool = np.empty((batch, 3))
    immersed = np.zeros(batch, dtype=bool)
    for t in range(int(half.max())):
        obs, _, _, _ = core.step(strategy.act(obs))
        now = half == t + 1
        heights[now] = core.sim.heights[now]
        tool[now] = core.sim.tool_pos[now]
        immersed[now] = core.sim.immersed()[now]
    return heights, tool, float(immersed.mean())


def errors(scene: Scene, perception: PerceptionConfig, sand) -> dict[str, float]:
    batch = scene.heights.shape[0]
    source = ReconstructedHeights(WithPerception(sand, perception), batch)
    source.reset([np.random.default_rng([1, k]) for k in range(batch)], np.arange(batch))
    rebuilt = source.observe(FrozenSim(sand, scene.heights, scene.tool))
    err_mm = np.abs(rebuilt - scene.heights) * 1000.0
    goal = scene.goal_mask
    row = {
        "box_mean": float(err_mm.mean()),
        "box_max": float(err_mm.max()),
        "unseen": float(100.0 * (~source.last.observed).mean()),
    }
    if goal.any():
        row["goal_mean"] = float(err_mm[goal].mean())
        row["goal_max"] = float(err_mm[goal].max())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-family", type=int, default=25, help="test goals per family")
    parser.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    args = parser.parse_args()

    config = EnvConfig()
    sand = config.sand
    goal_set = load_goal_set(default_goal_set_path("test"))
    families = np.asarray(goal_set.families)
    scenes = [
        Scene(
            "flat bed",
            np.full((args.per_family, *sand.grid_shape), sand.h0),
            np.full((args.per_family, 3), np.nan),
            np.zeros((args.per_family, *sand.grid_shape), dtype=bool),
        )
    ]
    chosen = []
    for family in dict.fromkeys(families.tolist()):  # file order, each once
        index = np.flatnonzero(families == family)[: args.per_family]
        goals = goal_set.heights[index]
        chosen.append(goals)
        scenes.append(
            Scene(
                "L" if family == "l" else family,
                goals,
                np.full((index.size, 3), np.nan),
                goal_mask(goals, sand.h0),
            )
        )
    goals = np.concatenate(chosen)
    heights, tool, share = mid_episode(config, goals)
    print(f"mid-episode: B-CPP halfway through its plan, the tool in the sand in {share:.0%}")
    scenes.append(Scene("mid-episode", heights, tool, goal_mask(goals, sand.h0)))

    settings = {"clean": PerceptionConfig(), "noisy": PerceptionConfig(noise=NoiseConfig())}
    table = Table(title="H^R against H^P: |error| [mm], unseen cells [%]")
    for column in ("scene", "camera", "goal mean", "goal max", "box mean", "box max", "unseen"):
        table.add_column(column, justify="left" if column in ("scene", "camera") else "right")
    fills = {
        "clean, nearest fill": PerceptionConfig(fill=Fill.NEAREST),
        "clean, interpolated fill": PerceptionConfig(fill=Fill.INTERPOLATE),
    }
    rows = []
    for scene in scenes:
        extra = fills if scene is scenes[-1] else {}  # only the tool leaves cells unseen
        for label, perception in {**settings, **extra}.items():
            row = errors(scene, perception, sand)
            rows.append((scene.name, label, row))
            goal_mean = f"{row['goal_mean']:.2f}" if "goal_mean" in row else "-"
            goal_max = f"{row['goal_max']:.2f}" if "goal_max" in row else "-"
            table.add_row(scene.name, label, goal_mean, goal_max, f"{row['box_mean']:.2f}",
                          f"{row['box_max']:.2f}", f"{row['unseen']:.1f}")  # fmt: skip
    Console().print(table)
    if args.markdown:
        print("| scene | camera | goal mean | goal max | box mean | box max | unseen [%] |")
        print("|---|---|---:|---:|---:|---:|---:|")
        for name, label, row in rows:
            goal = (
                (f"{row['goal_mean']:.2f}", f"{row['goal_max']:.2f}")
                if "goal_mean" in row
                else ("-", "-")
            )
            print(f"| {name} | {label} | {goal[0]} | {goal[1]} | {row['box_mean']:.2f} | "
                  f"{row['box_max']:.2f} | {row['unseen']:.1f} |")  # fmt: skip
    clean = [r for _, label, r in rows if label == "clean"]
    family_mean = np.mean([r["box_mean"] for r in clean[1:-1]])
    print(
        f"flat_max_mm={clean[0]['box_max']:.2g} goals_mean_mm={family_mean:.3f} "
        f"mid_mean_mm={clean[-1]['box_mean']:.3f}"
    )


if __name__ == "__main__":
    main()
