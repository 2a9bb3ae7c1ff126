"""Sand model v1 against the same reference yardstick as today's models, in one process.

The issue that asked for sand model v3 set its speed target by v1's ratio to the reference model
(about 4,300 x at B = 1 and 10,600 x at B = 256), measured against one 40-step episode of the
reference. That episode is no yardstick (the reference's cost varies from about 5 to 450 steps
per CPU-second between single episodes of the same random walk; see ``sim_throughput.py``).
This script puts v1 back on today's yardstick: it extracts v1's simulator from the project's
git history (commit ``V1_COMMIT``, the last before v2; git must be on the PATH and the history
present) into a temporary package, runs it, and the models named by ``--model``, on the same
random walks as ``sim_throughput.py`` (same seed, same moves), and divides their rates per
CPU-second by the reference's on the first ``--reference-episodes`` B = 1 walks.

``--breakdown`` adds two cut-down copies of v3 on the same walks, to show what its settling
costs: without the isotropic 2 x 2 quads, and with every settling cut to one sweep (the
sand is then left unsettled: a bound on what a faster settling algorithm could buy, not a
model).

Usage: ``python benchmarks/sim_throughput_v1.py [--model v2 v3] [--reference-episodes 10]
[--episodes-b1 100] [--episodes-b256 5] [--seed 0] [--breakdown]``. The last line is
``v1_ratio_b1=<x> v1_ratio_b256=<y>`` (per CPU-second).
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

from sandshape.sim import SandConfig, SandSim
from sandshape.sim.config import SandModel

V1_COMMIT = "6b383c2"  # "sim: one ring-weight function ...", the last commit before v2


def extract_simulator(root: Path, commit: str, package: str) -> Path:
    """Write ``sandshape.sim`` as of ``commit`` as the package ``<package>.sim`` under ``root``
    (its own imports renamed; the rest of ``sandshape`` stays today's); returns ``root``."""
    target = root / package / "sim"
    target.mkdir(parents=True)
    (root / package / "__init__.py").write_text("")
    repo = Path(__file__).resolve().parent.parent

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True,
                              check=True).stdout  # fmt: skip

    for name in git("ls-tree", "--name-only", f"{commit}:sandshape/sim").split():
        if name.endswith(".py"):
            source = git("show", f"{commit}:sandshape/sim/{name}")
            (target / name).write_text(source.replace("sandshape.sim", f"{package}.sim"))
    return root


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", nargs="*", choices=[m.value for m in SandModel],
                        default=[SandModel.V2.value, SandModel.V3.value])  # fmt: skip
    parser.add_argument("--reference-episodes", type=int, default=10)
    parser.add_argument("--episodes-b1", type=int, default=100)
    parser.add_argument("--episodes-b256", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--breakdown", action="store_true", help="also v3 with less settling")
    args = parser.parse_args()
    if not 1 <= args.reference_episodes <= args.episodes_b1:
        parser.error("--reference-episodes must lie between 1 and --episodes-b1")
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        sys.path.insert(0, str(extract_simulator(Path(tmp), V1_COMMIT, "sandshape_v1")))
        v1 = importlib.import_module("sandshape_v1.sim")
        v1.SandSim.unconverged = lambda self: np.zeros(1, dtype=np.int64)  # v1 had no counter
        models = {"v1": (v1.SandConfig(), v1.SandSim)}
        models |= {name: (SandConfig.of(name), SandSim) for name in args.model}
        if args.breakdown:
            models["v3 without quads"] = (SandConfig.v3(isotropic_settling=False), SandSim)
            models["v3, one sweep per settling"] = (SandConfig.v3(relax_max_iter=1), SandSim)
        timings = {}
        for name, (config, simulator) in models.items():
            bench.SandSim = simulator  # time_sandshape builds its simulator by this name
            draws = np.random.default_rng(args.seed)  # every model on the same walks
            b1 = bench.time_sandshape(config, 1, args.episodes_b1, draws)
            b256 = bench.time_sandshape(config, 256, args.episodes_b256, draws)
            timings[name] = (b1, b256)
            print(f"{name}: {b1.rates()[1]:.0f} env-steps per CPU-second at B=1,"
                  f" {b256.rates()[1]:.0f} at B=256")  # fmt: skip
    bench.SandSim = SandSim
    first = timings["v1"][0].moves[: args.reference_episodes]
    for name, (b1, _) in timings.items():
        same = all(np.array_equal(a, b) for a, b in zip(first, b1.moves, strict=False))
        if not same:
            raise SystemExit(f"{name} did not run the same walks as v1")
    reference = bench.time_reference(SandConfig(), first)
    ref_cpu = reference.rates()[1]
    per_episode = ", ".join(f"{bench.STEPS / c:.1f}" for c in reference.cpu)
    print(f"reference: {ref_cpu:.2f} steps per CPU-second over {args.reference_episodes}"
          f" episodes (per episode {per_episode})")  # fmt: skip
    for name, (b1, b256) in timings.items():
        print(f"{name} per CPU-second, same moves: ratio_b1="
              f"{b1.rates(args.reference_episodes)[1] / ref_cpu:.0f}"
              f" ratio_b256={b256.rates()[1] / ref_cpu:.0f}")  # fmt: skip
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the end")
    b1, b256 = timings["v1"]
    print(f"v1_ratio_b1={b1.rates(args.reference_episodes)[1] / ref_cpu:.1f}"
          f" v1_ratio_b256={b256.rates()[1] / ref_cpu:.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
