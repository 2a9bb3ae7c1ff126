"""Today's simulator against the one at a git commit: same walks, one process, bit for bit.

A change to the simulator's kernels that should only make them faster is measured here. The
script extracts ``sandshape.sim`` as of ``--commit`` (git must be on the PATH and the history
present) into a temporary package, then runs both simulators on the same random walks as
``sim_throughput.py`` (40 steps of moves of up to 4 cm per axis), at B = 1 and B = 256, for each
model named, taking turns ``--repeats`` times so that the load of the machine falls on both
alike. It prints the median env-steps per CPU-second of each, their ratio, and whether the
final heights of every box are the same to the bit.

Usage: ``python benchmarks/sim_against_commit.py [--commit HEAD~1] [--model v3 v2]
[--episodes-b1 60] [--episodes-b256 2] [--repeats 3] [--seed 11]``. The last line is
``ratio_b1=<x> ratio_b256=<y>`` of the first model (today's rate over the commit's).
"""

from __future__ import annotations

import argparse
import importlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import sim_throughput as bench
from sim_throughput_v1 import extract_simulator

from sandshape.sim import SandConfig, SandSim
from sandshape.sim.config import SandModel


def rate(simulator, config, batch: int, episodes: int, seed: int) -> tuple[float, np.ndarray]:
    """Env steps per CPU-second of ``simulator`` over ``sim_throughput``'s walks of ``seed``
    (the same walks for every simulator) and every box's heights after the last one."""
    bench.SandSim = simulator  # time_sandshape builds its simulator by this name
    try:
        timing = bench.time_sandshape(config, batch, episodes, np.random.default_rng(seed))
    finally:
        bench.SandSim = SandSim
    return timing.rates()[1], timing.heights


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commit", default="HEAD~1")
    parser.add_argument("--model", nargs="+", choices=[m.value for m in SandModel],
                        default=[SandModel.V3.value, SandModel.V2.value])  # fmt: skip
    parser.add_argument("--episodes-b1", type=int, default=60)
    parser.add_argument("--episodes-b256", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    if min(args.episodes_b1, args.episodes_b256, args.repeats) < 1:
        parser.error("--episodes-b1, --episodes-b256 and --repeats must be at least 1")
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        try:
            root = extract_simulator(Path(tmp), args.commit, "sandshape_then")
        except (OSError, subprocess.CalledProcessError) as error:
            stderr = getattr(error, "stderr", "") or str(error)
            parser.error(f"cannot read sandshape/sim at {args.commit!r}: {stderr.strip()}")
        sys.path.insert(0, str(root))
        then = importlib.import_module("sandshape_then.sim")
        ratios = []
        for model in args.model:
            for batch, episodes in ((1, args.episodes_b1), (256, args.episodes_b256)):
                old, new = [], []
                for _ in range(args.repeats):
                    old_rate, old_heights = rate(
                        then.SandSim, then.SandConfig.of(model), batch, episodes, args.seed
                    )
                    new_rate, new_heights = rate(
                        SandSim, SandConfig.of(model), batch, episodes, args.seed
                    )
                    old.append(old_rate)
                    new.append(new_rate)
                ratio = float(np.median(new) / np.median(old))
                ratios.append(ratio)
                same = "the same" if np.array_equal(old_heights, new_heights) else "DIFFERENT"
                print(f"{model} B={batch}: {args.commit} {np.median(old):.0f}, today"
                      f" {np.median(new):.0f} env-steps per CPU-second ({ratio:.2f} x);"
                      f" heights {same} to the bit")  # fmt: skip
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end")
    print(f"ratio_b1={ratios[0]:.2f} ratio_b256={ratios[1]:.2f}")


if __name__ == "__main__":
    main()
