"""How fast `sandshape evaluate --method bcpp,rand` runs: 100 paired episodes per method.

Runs the shipped test goals twice in one process, once one episode at a time (the baseline a
naive harness would be) and once batched as the CLI does, and prints times, episodes per second
and the speed-up. Target: the batched run finishes in under 30 s on 2 cores.

    python benchmarks/evaluate_speed.py [--episodes 100]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from sandshape.evaluate import EvalConfig, evaluate

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the shared command line beside this file

from paired import paired_episode_args  # noqa: E402


def timed(goals, config: EvalConfig) -> float:
    start = time.perf_counter()
    evaluate("bcpp,rand", goals, config)
    return time.perf_counter() - start


def main() -> None:
    args, goals = paired_episode_args(__doc__.splitlines()[0])
    evaluate("bcpp,rand", goals, EvalConfig(episodes=2, batch_size=2))  # compile the kernels
    episodes = 2 * args.episodes  # paired: every episode runs once per method
    baseline = timed(goals, EvalConfig(episodes=args.episodes, batch_size=1))
    batched = timed(goals, EvalConfig(episodes=args.episodes, batch_size=args.batch_size))
    print(f"one episode at a time: {baseline:.2f} s, {episodes / baseline:.1f} episodes/s")
    print(f"batched (B={args.batch_size}): {batched:.2f} s, {episodes / batched:.1f} episodes/s")
    print(
        f"evaluate_s={batched:.2f} episodes_per_s={episodes / batched:.1f} "
        f"speedup_vs_unbatched={baseline / batched:.2f} target_met={batched < 30}"
    )


if __name__ == "__main__":
    main()
