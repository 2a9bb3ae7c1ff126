"""What the MPC planner costs: planning time per decision, and Height Diff against its budget.

1. Planning time per decision with the default settings at B = 1 (episodes one at a time) and
   per decision per box at B = 100 (all episodes in one batch), timed around ``act`` only (the
   environment's own step is not planning). Target: <= 50 ms per decision on 2 cores.
2. Height Diff of paired episodes against the planning budget ``samples x horizon``
   (``iters`` at its default), beside B-CPP on the same episodes; written to
   ``docs/mpc_budget.png``.

The episodes come from ``--goals``, by default the validation goals (held out of the training
set): MPC's presets are chosen here, so the test set stays untouched.

    python benchmarks/mpc_speed.py [--goals validation] [--episodes 20] [--timing-episodes 10]
        [--out PNG]

The last line is ``ms_per_decision_b1=... ms_per_decision_per_box_b100=... target_met=...``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from sandshape.commands.goal_choice import load_goals
from sandshape.env.config import EnvConfig
from sandshape.episodes import episode_batch, episode_metrics, rollout
from sandshape.planners import BcppStrategy
from sandshape.planners.mpc import MpcConfig, MpcStrategy

BUDGETS = ((16, 2), (16, 4), (32, 3), (32, 4), (64, 4), (64, 6), (128, 4), (128, 8))
"""``(samples, horizon)`` of the budget curve."""


class TimedMpc(MpcStrategy):
    """MPC that adds up the wall time of its decisions."""

    def reset(self, batch, obs):
        super().reset(batch, obs)
        self.planning_s = 0.0

    def act(self, obs):
        start = time.perf_counter()
        actions = super().act(obs)
        self.planning_s += time.perf_counter() - start
        return actions


def run(config: MpcConfig, goals, episodes: np.ndarray, env: EnvConfig, batch_size: int):
    """Height Diff per episode and planning seconds per (box-)decision."""
    diffs, seconds, decisions = [], 0.0, 0
    for start in range(0, len(episodes), batch_size):
        batch = episode_batch("mpc", goals, episodes[start : start + batch_size], 0, env)
        strategy = TimedMpc(config)
        diffs.append(episode_metrics(batch, rollout(strategy, batch))["height_diff_mm"])
        seconds += strategy.planning_s
        decisions += strategy.decisions
    return np.concatenate(diffs), seconds / max(decisions, 1)


def plot(budgets, means, sems, ms, bcpp: float, path: Path) -> None:
    from sandshape.viz import new_figure, save_figure

    figure = new_figure((9, 3.8))
    left, right = figure.subplots(1, 2)
    product = [s * h for s, h in budgets]
    left.errorbar(product, means, yerr=sems, marker="o", capsize=3, label="MPC")
    left.axhline(bcpp, color="tab:red", linestyle="--", label="B-CPP")
    left.axhline(0.6 * bcpp, color="tab:red", linestyle=":", label="0.6 x B-CPP")
    for (s, h), x, y in zip(budgets, product, means, strict=True):
        left.annotate(f"{s}x{h}", (x, y), textcoords="offset points", xytext=(4, 6), fontsize=7)
    left.set_xscale("log")
    left.set_xlabel("planning budget: samples x horizon")
    left.set_ylabel("Height Diff [mm] (mean ± s.e.)")
    left.legend(fontsize=8)
    right.plot(product, ms, marker="o")
    right.axhline(50, color="tab:gray", linestyle=":", label="50 ms")
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlabel("planning budget: samples x horizon")
    right.set_ylabel("planning time per decision per box [ms]")
    right.legend(fontsize=8)
    figure.tight_layout()
    save_figure(figure, path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per budget point")
    parser.add_argument("--timing-episodes", type=int, default=10, help="episodes timed at B=1")
    parser.add_argument("--out", type=Path, default=Path("docs/mpc_budget.png"))
    parser.add_argument(
        "--goals", default="validation", help="goal file, or test, train or validation"
    )
    args = parser.parse_args()
    goals, described = load_goals(args.goals)
    print(f"goals: {described}")
    env = EnvConfig()
    print(f"load: {os.getloadavg()[0]:.2f} (1-min average) on {os.cpu_count()} cores")
    run(MpcConfig(horizon=2, samples=8, iters=1, elites=2), goals, np.arange(2), env, 2)  # JIT

    default = MpcConfig()
    _, b1 = run(default, goals, np.arange(args.timing_episodes), env, 1)
    diffs100, b100 = run(default, goals, np.arange(100), env, 100)
    print(f"default ({default.describe()})")
    print(f"B=1: {1e3 * b1:.1f} ms per decision ({args.timing_episodes} episodes)")
    print(f"B=100: {1e3 * b100:.1f} ms per decision per box; Height Diff {diffs100.mean():.2f} mm")

    episodes = np.arange(args.episodes)
    batch = episode_batch("bcpp", goals, episodes, 0, env)
    bcpp = float(episode_metrics(batch, rollout(BcppStrategy(), batch))["height_diff_mm"].mean())
    means, sems, ms = [], [], []
    for samples, horizon in BUDGETS:
        config = MpcConfig(samples=samples, horizon=horizon, elites=max(2, samples // 8))
        diffs, per_box = run(config, goals, episodes, env, len(episodes))
        means.append(diffs.mean())
        sems.append(diffs.std(ddof=1) / np.sqrt(diffs.size))
        ms.append(1e3 * per_box)
        print(
            f"samples={samples:4d} horizon={horizon}: Height Diff {means[-1]:.2f} ± "
            f"{sems[-1]:.2f} mm, {ms[-1]:.1f} ms per decision per box (B={len(episodes)})"
        )
    print(f"B-CPP on the same {len(episodes)} episodes: {bcpp:.2f} mm")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    plot(BUDGETS, means, sems, ms, bcpp, args.out)
    print(f"budget curve written to {args.out}")
    print(
        f"ms_per_decision_b1={1e3 * b1:.1f} ms_per_decision_per_box_b100={1e3 * b100:.1f} "
        f"target_met={1e3 * b1 <= 50}"
    )


if __name__ == "__main__":
    main()
