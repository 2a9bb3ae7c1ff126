"""Choose a DAgger policy's stop threshold on validation episodes and record it in the file.

The stop head's threshold trades Height Diff for Execution steps (a lower threshold stops
sooner). The rule the shipped policies follow: among the candidate thresholds, the smallest
mean Height Diff whose Execution steps are fewer than the strongest B-CPP's on the same paired
validation episodes (Wilcoxon signed-rank p < 0.001); the recipe's default when none is. The
file's ``provenance.stop_threshold`` is what ``--method rl`` then acts with, and
``provenance.stop_threshold_choice`` says why, with every candidate's figures.

    python benchmarks/choose_stop_threshold.py --policy runs/ego_s1/best.safetensors \
        --write policies/default.safetensors

Smoke path (a minute): ``--episodes 4 --seeds 0 --thresholds 0.5,0.05``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sandshape.atomic import atomic_write
from sandshape.commands.goal_choice import validation_goal_set
from sandshape.evaluate.chunks import EvalConfig
from sandshape.evaluate.harness import evaluate, pooled_values
from sandshape.evaluate.seeds import parse_seeds
from sandshape.evaluate.stats import wilcoxon_p
from sandshape.policy.file import META_KEY, read_header
from sandshape.policy.strategy import DEFAULT_STOP_THRESHOLD

P_RULE = 1e-3


def choose(policy: str, thresholds: list[float], seeds: list[int], episodes: int, workers: int):
    """``(threshold, choice text, rows)`` by the module's rule."""
    methods = ["bcpp", *(f"rl:path={policy},stop_threshold={t:g}" for t in thresholds)]
    goals = validation_goal_set()
    evaluations = [
        evaluate(methods, goals, EvalConfig(episodes=episodes, seed=s, workers=workers))
        for s in seeds
    ]
    base_hd = pooled_values(evaluations, "bcpp", "height_diff_mm")
    base_steps = pooled_values(evaluations, "bcpp", "execution_steps")
    rows = []
    for t, method in zip(thresholds, methods[1:], strict=True):
        hd = pooled_values(evaluations, method, "height_diff_mm")
        steps = pooled_values(evaluations, method, "execution_steps")
        p = wilcoxon_p(steps, base_steps)
        fewer = steps.mean() < base_steps.mean() and p < P_RULE
        rows.append(
            {
                "threshold": t,
                "height_diff_mm": float(hd.mean()),
                "execution_steps": float(steps.mean()),
                "p_steps": p,
                "fewer": bool(fewer),
            }
        )
    allowed = [r for r in rows if r["fewer"]]
    best = min(allowed, key=lambda r: r["height_diff_mm"]) if allowed else None
    chosen = best["threshold"] if best else DEFAULT_STOP_THRESHOLD
    figures = ", ".join(
        f"{r['threshold']:g} {r['height_diff_mm']:.2f} mm/{r['execution_steps']:.1f} steps "
        f"(p = {r['p_steps']:.1g})"
        for r in rows
    )
    text = (
        f"smallest Height Diff with fewer Execution steps than B-CPP (Wilcoxon p < {P_RULE:g}) "
        f"on {base_hd.size} paired validation episodes (seeds {','.join(map(str, seeds))}, "
        f"the validation goals): {figures}; B-CPP {base_hd.mean():.2f}/{base_steps.mean():.1f}"
        + ("" if best else f"; none qualified: the default {DEFAULT_STOP_THRESHOLD:g}")
    )
    return chosen, text, rows


def write_with_threshold(source: str, target: Path, threshold: float, text: str) -> None:
    """``source``'s weights and header, with the threshold and its reason, written to
    ``target`` whole or not at all."""
    from safetensors.numpy import load_file, save

    header = read_header(source)
    header.setdefault("provenance", {}).update(stop_threshold=threshold, stop_threshold_choice=text)
    data = save(load_file(source), metadata={META_KEY: json.dumps(header)})
    with atomic_write(target) as handle:
        handle.write(data)
    read_header(target)  # what was written reads back


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", required=True)
    parser.add_argument("--thresholds", default="0.5,0.2,0.1,0.07,0.05,0.03")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--write", type=Path, default=None, help="the policy file to write")
    args = parser.parse_args()
    thresholds = [float(t) for t in args.thresholds.split(",")]
    chosen, text, rows = choose(
        args.policy, thresholds, parse_seeds(args.seeds), args.episodes, args.workers
    )
    for row in rows:
        print(json.dumps(row))
    print(f"chosen: {chosen:g} ({text})")
    if args.write:
        write_with_threshold(args.policy, args.write, chosen, text)
        print(f"written: {args.write}")


if __name__ == "__main__":
    main()
