"""Throughput of the sand simulator against the paper's reference sand model.

Runs 40-step episodes of random tool moves (uniform increments of up to 4 cm per axis, the
tool starting 2 cm above the sand over the central area, positions clipped to the box as an
environment would) through ``SandSim`` at B = 1 and B = 256, and one 40-step episode of the same
moves through the paper's released sand model (re-implemented in NumPy in
``benchmarks/reference_model.py``, on its own 60 x 30 grid in mm, box-centred) in the same
process. JIT compilation is excluded (a warm-up episode runs first). Timings are wall-clock;
the machine's load average is printed with them.

The reference model's cost depends strongly on the moves: over single 40-step episodes of the
same random walk it runs anywhere from about 8 to 250 steps per second (an episode whose tool
stays above the sand settles in a sweep or two). One episode is therefore no yardstick: the
reference runs ``--reference-episodes`` episodes (default 5), the first ones of the B = 1 moves,
and the "same moves" ratios divide sandshape's rate on exactly those episodes by the
reference's. The older single-episode ratio (the reference on the one episode drawn after the
first model's) is printed too, labelled as such, so earlier records stay comparable.

Usage: ``python benchmarks/sim_throughput.py [--episodes-b1 N] [--episodes-b256 N] [--seed S]
[--reference-episodes K] [--model v3 [v2]] [--sub-cell-size M]``. Each model named (default v3;
``SandConfig()`` is v2) is timed against the same reference runs.
The last line is ``ratio_b1=<x> ratio_b256=<y>`` of the first model against the reference on
the same moves (wall clock; at B = 256 against the reference's rate over its episodes); the
lines before it give the same ratios per CPU-second of each (all threads of this process),
which other processes on the cores disturb less than wall-clock rates.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sand_probes import random_tool_walk

from sandshape.sim import SandConfig, SandSim
from sandshape.sim.config import SandModel

STEPS = 40
MAX_INCREMENT = 0.04  # m per axis per step
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the yardstick beside this file

from reference_model import ReferenceSandModel  # noqa: E402


def random_moves(
    rng: np.random.Generator, batch: int, config: SandConfig, steps: int = STEPS
) -> np.ndarray:
    """``(steps, batch, 3)`` tool positions [m] of one episode per box, inside the box."""
    return random_tool_walk(rng, batch, steps, config, max_increment=MAX_INCREMENT)


@dataclass
class Timing:
    """Per-episode timings of one batch size: wall-clock and CPU seconds (all threads of this
    process), the moves, the share of episode ends with the tool in the sand, the worst volume
    drift, the unconverged settlings and the final heights."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    moves: list[np.ndarray] = field(default_factory=list)
    in_sand: float = 0.0
    drift: float = 0.0
    unconverged: int = 0
    heights: np.ndarray | None = None  # every box's heights after the last episode

    def rates(self, episodes: int | None = None) -> tuple[float, float]:
        """Env steps per second (wall clock, per CPU-second) over the first ``episodes``."""
        k = len(self.wall) if episodes is None else episodes
        steps = sum(m.shape[0] * m.shape[1] for m in self.moves[:k])
        return steps / sum(self.wall[:k]), steps / sum(self.cpu[:k])


def time_sandshape(
    config: SandConfig, batch: int, episodes: int, rng: np.random.Generator
) -> Timing:
    """Time ``episodes`` random-walk episodes of ``batch`` boxes (after a warm-up episode)."""
    sim = SandSim(config, batch)
    sim.reset()
    for pos in random_moves(rng, batch, config):  # warm-up: compile the kernels
        sim.step(pos)
    timing = Timing()
    in_sand = 0
    for _ in range(episodes):
        sim.reset()
        volume0 = sim.volume()
        moves = random_moves(rng, batch, config)
        start, start_cpu = time.perf_counter(), time.process_time()
        for pos in moves:
            sim.step(pos)
        timing.wall.append(time.perf_counter() - start)
        timing.cpu.append(time.process_time() - start_cpu)
        timing.moves.append(moves)
        timing.unconverged += int(sim.unconverged().sum())
        # counted outside the timed loop: once per episode, the last step's contact only
        in_sand += int(sim.in_sand().sum())
        drift = float(np.max(np.abs(sim.volume() - volume0) / volume0))
        timing.drift = max(timing.drift, drift)
    timing.in_sand = in_sand / (batch * episodes)
    timing.heights = sim.heights.copy()
    return timing


def time_reference(config: SandConfig, episodes: list[np.ndarray]) -> Timing:
    """Time the reference model (one box) on the moves of each of ``episodes`` (``(steps, 1,
    3)`` positions [m] each, sandshape's own)."""
    model = ReferenceSandModel()
    width, depth = config.box_size
    timing = Timing()
    for moves in episodes:
        # box corner [m] -> box centre [mm]
        x_mm = (moves[:, 0, 0] - width / 2) * 1000.0
        y_mm = (moves[:, 0, 1] - depth / 2) * 1000.0
        z_mm = moves[:, 0, 2] * 1000.0
        model.step(float(x_mm[0]), float(y_mm[0]), float(z_mm[0]) + 100.0)  # warm-up, above sand
        model.reset()
        start, start_cpu = time.perf_counter(), time.process_time()
        for x, y, z in zip(x_mm, y_mm, z_mm, strict=True):
            model.step(float(x), float(y), float(z))
        timing.wall.append(time.perf_counter() - start)
        timing.cpu.append(time.process_time() - start_cpu)
        timing.moves.append(moves)
    return timing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes-b1", type=int, default=100)
    parser.add_argument("--episodes-b256", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--reference-episodes", type=int, default=5,
        help="episodes the reference model runs (the first ones of the B = 1 moves)",
    )  # fmt: skip
    parser.add_argument(
        "--model", nargs="+", choices=[m.value for m in SandModel], default=[SandModel.V3.value],
        help="sand models to time (default v3)",
    )  # fmt: skip
    parser.add_argument(
        "--sub-cell-size", type=float, default=None,
        help="SandConfig.sub_cell_size [m] (0: none; default: the model's)",
    )  # fmt: skip
    args = parser.parse_args()
    if not 1 <= args.reference_episodes <= args.episodes_b1:
        parser.error("--reference-episodes must lie between 1 and --episodes-b1")
    overrides = {} if args.sub_cell_size is None else {"sub_cell_size": args.sub_cell_size or None}
    configs = {name: SandConfig.of(name, **overrides) for name in args.model}
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
    k_ref = args.reference_episodes
    timings = {}
    for k, (name, config) in enumerate(configs.items()):
        # every model on the same moves; the legacy reference episode is the one drawn after
        # the first model's moves, the same one whatever the models
        draws = np.random.default_rng(args.seed)
        if k == 0:
            rng = draws
        print(f"sand model {name} (sub-cells per cell: {config.subdivision})")
        b1 = time_sandshape(config, 1, args.episodes_b1, draws)
        wall, cpu = b1.rates()
        print(
            f"sandshape B=1:   {wall:10.0f} env-steps/s  ({cpu:.0f} per CPU-second;"
            f" {args.episodes_b1} episodes x {STEPS} steps; tool in sand at {100 * b1.in_sand:.0f}%"
            f" of episode ends; volume drift {b1.drift:.1e}; unconverged settlings"
            f" {b1.unconverged})"
        )
        b256 = time_sandshape(config, 256, args.episodes_b256, draws)
        wall, cpu = b256.rates()
        print(
            f"sandshape B=256: {wall:10.0f} env-steps/s  ({cpu:.0f} per CPU-second;"
            f" {args.episodes_b256} episodes x {STEPS} steps x 256 boxes; volume drift"
            f" {b256.drift:.1e}; unconverged settlings {b256.unconverged})"
        )
        timings[name] = (b1, b256)
    config = next(iter(configs.values()))
    first_b1 = next(iter(timings.values()))[0]
    reference = time_reference(config, first_b1.moves[:k_ref])
    ref_wall, ref_cpu = reference.rates()  # over the episodes together: steps / summed time
    per_episode = ", ".join(f"{STEPS / c:.1f}" for c in reference.cpu)
    print(
        f"reference 60x30: {ref_wall:10.1f} steps/s      ({ref_cpu:.1f} per CPU-second;"
        f" {k_ref} episodes x {STEPS} steps, 1 box, the first B=1 episodes; per episode"
        f" {per_episode} per CPU-second)"
    )
    legacy_wall, legacy_cpu = time_reference(config, [random_moves(rng, 1, config)]).rates()
    print(
        f"reference, legacy single episode: {legacy_wall:.1f} steps/s ({legacy_cpu:.1f} per"
        " CPU-second; the one episode drawn after the first model's moves, as recorded before)"
    )
    for name, (b1, b256) in timings.items():
        same_wall, same_cpu = b1.rates(k_ref)
        wall_b256, cpu_b256 = b256.rates()
        wall_b1, cpu_b1 = b1.rates()
        print(
            f"{name} per CPU-second: ratio_b1={same_cpu / ref_cpu:.1f}"
            f" ratio_b256={cpu_b256 / ref_cpu:.1f} (insensitive to other processes on the cores)"
        )
        print(f"{name} wall clock: ratio_b1={same_wall / ref_wall:.1f}"
              f" ratio_b256={wall_b256 / ref_wall:.1f}")  # fmt: skip
        print(f"{name} legacy (single reference episode, wall clock): ratio_b1="
              f"{wall_b1 / legacy_wall:.1f} ratio_b256={wall_b256 / legacy_wall:.1f}")  # fmt: skip
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end")
    b1, b256 = next(iter(timings.values()))
    ratio_b1, ratio_b256 = b1.rates(k_ref)[0] / ref_wall, b256.rates()[0] / ref_wall
    print(f"ratio_b1={ratio_b1:.1f} ratio_b256={ratio_b256:.1f}")


if __name__ == "__main__":
    main()
