"""Training seeds of one recipe against the strongest B-CPP, and a leave-one-family-out run.

Every run's policy and B-CPP play the same paired test episodes (``--seeds`` evaluation seeds
of ``--episodes`` each); :func:`sandshape.evaluate.training_seeds.seed_study` gives each run's
figures, the across-run mean and spread, the IQM and ratio with intervals over seeds and
episodes, and the median run on these episodes; ``--ships RUN:WHY`` names the run that ships,
chosen on validation episodes (the median there), and why. ``--held-out RUN:FAMILY`` adds the
generalisation row: a run trained without FAMILY, on that family's test episodes, against the
run of the same seed trained with it (``--paired-with``) and against B-CPP.

    python benchmarks/training_seeds.py --runs runs/ego_s0 runs/ego_s1 runs/ego_s2 \
        --held-out runs/ego_nofresco:fresco --paired-with runs/ego_s0 \
        --out benchmarks/results/training_seeds.json

Smoke path (a minute): ``--episodes 4 --seeds 0`` on the shipped policies.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from sandshape.evaluate.chunks import EvalConfig
from sandshape.evaluate.harness import evaluate, family_of_episodes, pooled_values
from sandshape.evaluate.seeds import parse_seeds
from sandshape.evaluate.stats import wilcoxon_p
from sandshape.evaluate.training_seeds import seed_study
from sandshape.goals import default_goal_set_path, load_goal_set
from sandshape.policy.file import read_header
from sandshape.provenance import provenance

BASELINE = "bcpp"  # tool_depth=lowest, the strongest B-CPP (chosen on validation episodes)


def policy_of(run: str) -> str:
    """A run folder's best policy file, or the file itself."""
    path = Path(run)
    return str(path / "best.safetensors") if path.is_dir() else str(path)


def held_out_row(evaluations, held: str, family: str, paired: str) -> dict:
    """The held-out run against the paired run and B-CPP on ``family``'s episodes."""
    mine = np.concatenate([family_of_episodes(e) == family for e in evaluations])

    def scores(method: str) -> np.ndarray:
        return pooled_values(evaluations, method, "height_diff_mm")[mine]

    base, lofo, full = scores(BASELINE), scores(held), scores(paired)
    return {
        "family": family,
        "episodes": int(mine.sum()),
        "held_out_run": held,
        "paired_run": paired,
        "bcpp_mm": float(base.mean()),
        "held_out_mm": float(lofo.mean()),
        "paired_mm": float(full.mean()),
        "held_out_vs_bcpp": float(lofo.mean() / base.mean()),
        "paired_vs_bcpp": float(full.mean() / base.mean()),
        "p_held_out_vs_bcpp": wilcoxon_p(lofo, base),
        "p_held_out_vs_paired": wilcoxon_p(lofo, full),
    }


def run_header(policy: str) -> dict:
    """What each run's policy file says of its training (rounds, wall time, seed, commit)."""
    prov = read_header(policy).get("provenance", {})
    keys = ("seed", "rounds", "wall_time_s", "git_revision", "command", "labels")
    keys += ("gradient_updates",)
    return {k: prov[k] for k in keys if k in prov}


def plot_curves(policies: dict[str, str], path: Path) -> None:
    """Validation Height Diff per round of every run, B-CPP's and MPC's as lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    refs: dict[str, list[float]] = {"B-CPP": [], "MPC": []}
    for name, policy in policies.items():
        prov = read_header(policy).get("provenance", {})
        history = prov.get("history", [])
        ax.plot(
            [h["round"] for h in history], [h["height_diff_mm"] for h in history], "o-", label=name
        )
        for ref, key in (("B-CPP", "validation_bcpp"), ("MPC", "validation_mpc")):
            if key in prov:
                refs[ref].append(prov[key]["height_diff_mm"])
    for (ref, values), style in zip(refs.items(), ("k--", "k:"), strict=True):
        if values:
            ax.axhline(float(np.mean(values)), color="k", ls=style[1:], label=f"{ref} (mean)")
    ax.xaxis.set_major_locator(plt.MaxNLocator(integer=True))
    ax.set_xlabel("DAgger round")
    ax.set_ylabel("validation Height Diff [mm]")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run folders or policy files")
    parser.add_argument("--held-out", default=None, help="RUN:FAMILY, a leave-one-family-out run")
    parser.add_argument("--paired-with", default=None, help="the run of the held-out run's seed")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the validation curves")
    parser.add_argument(
        "--ships", default=None, help="the run that ships, chosen on validation, and why"
    )
    args = parser.parse_args()
    runs = [f"rl:{policy_of(r)}" for r in args.runs]
    methods = [BASELINE, *runs]
    held = family = None
    if args.held_out:
        run, family = args.held_out.rsplit(":", 1)
        held = f"rl:{policy_of(run)}"
        methods.append(held)
    goals = load_goal_set(default_goal_set_path("test"))
    started = time.perf_counter()
    evaluations = [
        evaluate(
            methods,
            goals,
            EvalConfig(episodes=args.episodes, seed=seed, workers=args.workers),
            progress=True,
        )
        for seed in parse_seeds(args.seeds)
    ]
    study = seed_study(evaluations, BASELINE, runs)
    result = {
        "provenance": provenance(),
        "evaluation_seeds": parse_seeds(args.seeds),
        "episodes_per_seed": args.episodes,
        "study": study,
        "run_headers": {r: run_header(r[3:]) for r in runs},
        "wall_time_s": time.perf_counter() - started,
    }
    if args.ships:
        run, why = args.ships.split(":", 1)
        result["ships"] = {"run": args.runs.index(run), "why": why}
    if held is not None:
        paired = f"rl:{policy_of(args.paired_with or args.runs[0])}"
        result["held_out"] = held_out_row(evaluations, held, family, paired)
        result["run_headers"][held] = run_header(held[3:])
    print(json.dumps({k: result[k] for k in ("study", "held_out") if k in result}, indent=1))
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    if args.plot:
        names = {f"seed {result['run_headers'][r].get('seed', '?')}": r[3:] for r in runs}
        if held is not None:
            names[f"without {family}"] = held[3:]
        plot_curves(names, args.plot)


if __name__ == "__main__":
    main()
