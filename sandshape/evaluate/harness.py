"""Paired evaluation: episode k has the same goal, placement and start for every method."""

from __future__ import annotations

import dataclasses
import os
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.episodes import check_placeable, paired_episode, placed_goal
from sandshape.env.rewards import shaping_distance
from sandshape.errors import ConfigError
from sandshape.evaluate import metrics
from sandshape.evaluate.methods import make_strategy, parse_methods
from sandshape.evaluate.mismatch import MismatchConfig, episode_world
from sandshape.goals import GoalSet, goal_mask
from sandshape.planners.base import EpisodeBatch, Strategy
from sandshape.sim.config import SandConfig

METRIC_NAMES = ("height_diff_mm", "changed_pct", "execution_steps")


@dataclass(frozen=True)
class EvalConfig:
    """How an evaluation runs.

    Parameters
    ----------
    episodes : int
        Number of paired episodes.
    seed : int
        Seed from which every episode's goal, placement and start derive.
    batch_size : int
        Episodes advanced together in one simulator call.
    workers : int
        Processes; results are identical to a serial run.
    snapshots : int
        Episodes whose goal and final height maps are kept for plots.
    mismatch : MismatchConfig, optional
        Run the episodes on a perturbed sand and start bed (strategies keep the nominal
        ``EnvConfig``); None runs them on the nominal sand.
    """

    episodes: int = 100
    seed: int = 0
    batch_size: int = 50
    workers: int = 1
    snapshots: int = 4
    mismatch: MismatchConfig | None = None

    def __post_init__(self) -> None:
        for name in ("episodes", "batch_size", "workers"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")


@dataclass
class MethodResult:
    """Per-episode values of one method, aligned by episode."""

    method: str
    values: dict[str, np.ndarray]
    snapshots: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    wall_time_s: float = 0.0

    @staticmethod
    def concatenate(parts: list[MethodResult]) -> MethodResult:
        parts = sorted(parts, key=lambda part: part.values["episode"][0])
        values = {key: np.concatenate([p.values[key] for p in parts]) for key in parts[0].values}
        snapshots = {k: v for p in parts for k, v in p.snapshots.items()}
        return MethodResult(parts[0].method, values, snapshots, sum(p.wall_time_s for p in parts))


@dataclass
class Evaluation:
    """All methods' results of one evaluation."""

    methods: list[str]
    results: dict[str, MethodResult]
    config: EvalConfig
    families: np.ndarray
    wall_time_s: float


def method_rng_key(method: str) -> int:
    """A stable integer for a method name (Python's ``hash`` is salted per process)."""
    return zlib.crc32(method.encode())


@dataclass
class Rollout:
    """How B episodes of one strategy ended."""

    final: np.ndarray
    """``(B, H, W)`` heights at each episode's last step [m]."""
    in_sand: np.ndarray
    """``(B, T)`` bool, tool immersed in the sand after each step."""
    horizon: np.ndarray
    """``(B,)`` episode lengths [steps]."""
    start: np.ndarray
    """``(B, H, W)`` heights at the start [m]."""


def rollout(
    strategy: Strategy,
    batch: EpisodeBatch,
    sand: SandConfig | None = None,
    start_heights: np.ndarray | None = None,
) -> Rollout:
    """Run a strategy on a batch of episodes: start, reset, act until each horizon.

    ``sand`` and ``start_heights`` ``(B, H, W)`` [m] replace the true sand model and the flat
    start bed (model mismatch); the strategy still sees ``batch.config``.
    """
    batch = batch.with_start(strategy.start_positions(batch))
    env_config = replace(batch.config, max_steps=np.iinfo(np.int32).max)
    core = ShapingCore(env_config if sand is None else replace(env_config, sand=sand), batch.size)
    obs = core.reset(batch.goals, batch.ee_start)
    if start_heights is not None:
        # the tool starts above the sand, so the bed can be swapped under it
        core.sim.set_state(dataclasses.replace(core.sim.get_state(), heights=start_heights))
        obs = core.observe()
    start = core.sim.heights.copy()
    strategy.bind_sim(core.sim.get_state)
    strategy.reset(batch, obs)
    horizon = np.asarray(strategy.horizon, dtype=np.int64)
    longest = int(horizon.max(initial=0))
    in_sand = np.zeros((batch.size, longest), dtype=bool)
    final = core.sim.heights.copy()
    for t in range(longest):
        actions = strategy.act(obs)
        actions[t >= horizon] = 0.0
        obs, _, _, info = core.step(actions)
        in_sand[:, t] = info["immersed"]
        ending = horizon == t + 1
        final[ending] = core.sim.heights[ending]
    return Rollout(final, in_sand, horizon, start)


def _take(batch: EpisodeBatch, index: np.ndarray) -> EpisodeBatch:
    return EpisodeBatch(
        batch.goals[index],
        batch.goal_masks[index],
        batch.ee_start[index],
        batch.config,
        tuple(batch.rngs[i] for i in index),
    )


def mismatched_rollout(
    strategy: Strategy,
    batch: EpisodeBatch,
    episodes: np.ndarray,
    seed: int,
    mismatch: MismatchConfig,
) -> Rollout:
    """:func:`rollout` on each episode's perturbed sand; episodes that share one sand model
    (the perturbation signs) run as one batch."""
    worlds = [episode_world(seed, int(k), batch.config.sand, mismatch) for k in episodes]
    beds = np.stack([bed for _, bed in worlds])
    groups: dict = {}
    for i, (sand, _) in enumerate(worlds):
        groups.setdefault(sand, []).append(i)
    parts = {
        sand: (np.array(idx), rollout(strategy, _take(batch, np.array(idx)), sand, beds[idx]))
        for sand, idx in groups.items()
    }
    longest = max(part.in_sand.shape[1] for _, part in parts.values())
    final, start = np.empty_like(batch.goals), np.empty_like(batch.goals)
    in_sand = np.zeros((batch.size, longest), dtype=bool)
    horizon = np.zeros(batch.size, dtype=np.int64)
    for idx, part in parts.values():
        final[idx], start[idx], horizon[idx] = part.final, part.start, part.horizon
        in_sand[idx, : part.in_sand.shape[1]] = part.in_sand
    return Rollout(final, in_sand, horizon, start)


def episode_metrics(batch: EpisodeBatch, result: Rollout) -> dict[str, np.ndarray]:
    """The paper's metrics and the final ``d_hat`` of each episode."""
    h0 = batch.config.sand.h0
    return {
        "height_diff_mm": metrics.height_diff_mm(batch.goals, result.final, batch.goal_masks),
        # changed from the start bed (flat at h0 unless the bed is perturbed)
        "changed_pct": metrics.changed_percent(result.final, batch.goal_masks, result.start),
        "changed_1mm_pct": metrics.changed_percent(
            result.final, batch.goal_masks, result.start, metrics.COARSE_CHANGED_TOL
        ),
        "execution_steps": metrics.execution_steps(result.in_sand, result.horizon),
        "steps": result.horizon,
        "d_hat_mm": shaping_distance(batch.goals, result.final, h0),
    }


def episode_batch(
    method: str, goals: GoalSet, episodes: np.ndarray, seed: int, env_config: EnvConfig
) -> EpisodeBatch:
    """The paired episodes ``episodes`` of an evaluation with ``seed``, as ``method`` gets them."""
    specs = [paired_episode(seed, int(k), len(goals), env_config) for k in episodes]
    placed = np.stack([placed_goal(goals, spec, env_config) for spec in specs])
    rngs = tuple(np.random.default_rng([seed, int(k), method_rng_key(method)]) for k in episodes)
    return EpisodeBatch(
        placed,
        goal_mask(placed, env_config.sand.h0),
        np.stack([s.ee_start for s in specs]),
        env_config,
        rngs,
    )


def run_episodes(
    method: str, goals: GoalSet, episodes: np.ndarray, config: EvalConfig, env_config: EnvConfig
) -> MethodResult:
    """Run ``method`` on the given paired episode indices as one batch."""
    start_time = time.perf_counter()
    specs = [paired_episode(config.seed, int(k), len(goals), env_config) for k in episodes]
    batch = episode_batch(method, goals, episodes, config.seed, env_config)
    placed = batch.goals
    if config.mismatch is None:
        result = rollout(make_strategy(method), batch)
    else:
        result = mismatched_rollout(
            make_strategy(method), batch, episodes, config.seed, config.mismatch
        )
    elapsed = time.perf_counter() - start_time
    values = {
        "episode": np.asarray(episodes, dtype=np.int64),
        "goal_index": np.array([s.goal_index for s in specs], dtype=np.int64),
        **episode_metrics(batch, result),
        "runtime_s": np.full(len(episodes), elapsed / max(len(episodes), 1)),
    }
    snapshots = {
        int(k): (placed[i], result.final[i]) for i, k in enumerate(episodes) if k < config.snapshots
    }
    return MethodResult(method, values, snapshots, elapsed)


def _limit_threads() -> None:
    # Worker processes share the cores: one numba thread each avoids oversubscription.
    import numba

    numba.set_num_threads(1)


def evaluate(
    methods: list[str] | str,
    goals: GoalSet,
    config: EvalConfig | None = None,
    env_config: EnvConfig | None = None,
    progress: bool = False,
) -> Evaluation:
    """Evaluate methods on the same paired episodes.

    Parameters
    ----------
    methods : list of str or str
        Method names (or one comma-separated string), the first is the reference of the tests.
    goals : GoalSet
        Test goals.
    config : EvalConfig, optional
        Episodes, seed, batching and workers.
    env_config : EnvConfig, optional
        Environment settings.
    progress : bool
        Show a progress bar (episodes per method).

    Returns
    -------
    Evaluation
    """
    from tqdm.auto import tqdm

    names = parse_methods(methods) if isinstance(methods, str) else parse_methods(",".join(methods))
    config = config or EvalConfig()
    env_config = env_config or EnvConfig(sand=_sand_of(goals))
    check_placeable(goals, env_config)
    chunk = min(config.batch_size, -(-config.episodes // config.workers))
    chunks = [
        np.arange(s, min(s + chunk, config.episodes)) for s in range(0, config.episodes, chunk)
    ]
    jobs = [(name, part) for name in names for part in chunks]
    started = time.perf_counter()
    parts: dict[str, list[MethodResult]] = {name: [] for name in names}
    bar = tqdm(
        total=config.episodes * len(names), unit="episode", disable=not progress, desc="evaluating"
    )
    if config.workers == 1:
        for name, part in jobs:
            parts[name].append(run_episodes(name, goals, part, config, env_config))
            bar.update(len(part))
    else:
        workers = min(config.workers, len(jobs), os.cpu_count() or 1)
        with ProcessPoolExecutor(
            workers, mp_context=get_context("spawn"), initializer=_limit_threads
        ) as pool:
            futures = [
                (name, len(part), pool.submit(run_episodes, name, goals, part, config, env_config))
                for name, part in jobs
            ]
            for name, size, future in futures:
                parts[name].append(future.result())
                bar.update(size)
    bar.close()
    results = {name: MethodResult.concatenate(parts[name]) for name in names}
    return Evaluation(
        names, results, config, np.asarray(goals.families), time.perf_counter() - started
    )


def _sand_of(goals: GoalSet):
    from sandshape.sim.config import SandConfig

    return SandConfig(
        grid_shape=tuple(goals.heights.shape[1:]),
        cell_size=float(goals.cell_size),
        h0=float(goals.h0),
    )
