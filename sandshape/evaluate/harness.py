"""Paired evaluation: episode k has the same goal, placement and start for every method."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
import warnings
import zlib
from collections import deque
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass, field, replace
from multiprocessing import get_context

import numpy as np

from sandshape.env.config import EnvConfig, is_integer
from sandshape.env.core import ShapingCore
from sandshape.env.embodiment import EMBODIMENTS
from sandshape.env.episodes import check_goals, paired_episode, placed_goal
from sandshape.env.height_source import HEIGHT_SOURCES, HeightSource
from sandshape.env.rewards import shaping_distance
from sandshape.errors import ConfigError
from sandshape.evaluate import metrics
from sandshape.evaluate.methods import MethodSpec, check_methods, make_strategy, parse_methods
from sandshape.evaluate.mismatch import MismatchConfig, episode_world
from sandshape.goals import GoalSet, goal_mask, sand_config_for
from sandshape.planners.base import EpisodeBatch, Strategy
from sandshape.sim.config import SandConfig

METRIC_NAMES = ("height_diff_mm", "changed_pct", "execution_steps")

#: Key of the height source's random stream: the same for every method, so a noisy sensor is
#: paired across methods like the goal, placement and start.
HEIGHT_SOURCE_KEY = zlib.crc32(b"height_source")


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
        for name in ("episodes", "seed", "batch_size", "workers", "snapshots"):
            if not is_integer(getattr(self, name)):
                raise ConfigError(f"{name} must be an integer, got {getattr(self, name)!r}")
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
    env_config: EnvConfig | None = None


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
    tool: np.ndarray
    """``(B, T + 1, 3)`` tool positions at the start and after each step [m]; past an
    episode's length, where its idle tool rests."""
    tracking_error: np.ndarray
    """``(B,)`` mean over each episode's steps of the embodiment's ``tracking_error_m`` [m];
    0 where it reports none (the kinematic tool)."""
    start: np.ndarray
    """``(B, H, W)`` heights at the start [m]."""


def rollout(
    strategy: Strategy,
    batch: EpisodeBatch,
    sensor_rngs: Sequence[np.random.Generator] | None = None,
    height_source: HeightSource | None = None,
    sand: SandConfig | None = None,
    start_heights: np.ndarray | None = None,
) -> Rollout:
    """Run a strategy on a batch of episodes: start, reset, act until each horizon, or until
    the strategy reports the episode :meth:`~sandshape.planners.base.Strategy.finished`.

    Parameters
    ----------
    strategy : Strategy
        The method.
    batch : EpisodeBatch
        Goals, starts, settings and the method's own generators.
    sensor_rngs : sequence of numpy.random.Generator, optional
        One per episode for the height source (see :func:`sensor_rngs`); default fixed ones.
    height_source : HeightSource, optional
        Default built from ``batch.config.height_source``.
    sand : SandConfig, optional
        The true sand model, replacing ``batch.config.sand`` (model mismatch); the strategy
        still sees ``batch.config``.
    start_heights : numpy.ndarray, optional
        ``(B, H, W)`` start bed [m] replacing the flat one (model mismatch).
    """
    batch = batch.with_start(strategy.start_positions(batch))
    env_config = replace(batch.config, max_steps=np.iinfo(np.int32).max)
    if sand is not None:
        env_config = replace(env_config, sand=sand)
    core = ShapingCore(env_config, batch.size, height_source)
    obs = core.reset(batch.goals, batch.ee_start, rngs=sensor_rngs)
    if start_heights is not None:
        # the tool starts above the sand, so the bed can be swapped under it
        core.sim.set_state(replace(core.sim.get_state(), heights=start_heights))
        obs = core.observe()
    start = core.sim.heights.copy()
    # a read-only handle on the true sand: copies only, a strategy cannot change it
    strategy.bind_sim(core.sim.get_state)
    strategy.bind_observed(core.observed)
    strategy.reset(batch, obs)
    horizon = np.array(strategy.horizon, dtype=np.int64)
    longest = int(horizon.max(initial=0))
    in_sand = np.zeros((batch.size, longest), dtype=bool)
    tool = np.empty((batch.size, longest + 1, 3))
    tool[:, 0] = core.ee_pos
    tracking = np.zeros(batch.size)
    final = core.sim.heights.copy()
    for t in range(longest):
        actions = strategy.act(obs)
        done = np.asarray(strategy.finished(), dtype=bool) & (horizon > t)
        horizon[done] = t  # completed before this step: its heights now are its final ones
        final[done] = core.sim.heights[done]
        if (horizon <= t).all():
            break
        actions[t >= horizon] = 0.0
        obs, _, _, info = core.step(actions)
        in_sand[:, t] = info["immersed"]
        tool[:, t + 1] = core.ee_pos
        tracking += np.where(t < horizon, info.get("tracking_error_m", 0.0), 0.0)
        ending = horizon == t + 1
        final[ending] = core.sim.heights[ending]
    last = int(horizon.max(initial=0))
    tracking /= np.maximum(horizon, 1)
    return Rollout(final, in_sand[:, :last], horizon, tool[:, : last + 1], tracking, start)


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
    sensors = sensor_rngs(seed, episodes)
    groups: dict = {}
    for i, (sand, _) in enumerate(worlds):
        groups.setdefault(sand, []).append(i)
    parts = []
    for sand, members in groups.items():
        idx = np.array(members)
        part = rollout(
            strategy, _take(batch, idx), [sensors[i] for i in idx], None, sand, beds[idx]
        )
        parts.append((idx, part))
    longest = max(part.in_sand.shape[1] for _, part in parts)
    final, start = np.empty_like(batch.goals), np.empty_like(batch.goals)
    in_sand = np.zeros((batch.size, longest), dtype=bool)
    tool = np.empty((batch.size, longest + 1, 3))
    horizon = np.zeros(batch.size, dtype=np.int64)
    tracking = np.zeros(batch.size)
    for idx, part in parts:
        final[idx], start[idx], horizon[idx] = part.final, part.start, part.horizon
        tracking[idx] = part.tracking_error
        steps = part.in_sand.shape[1]
        in_sand[idx, :steps] = part.in_sand
        tool[idx, : steps + 1] = part.tool
        tool[idx, steps + 1 :] = part.tool[:, -1:]  # the idle tool rests where it ended
    return Rollout(final, in_sand, horizon, tool, tracking, start)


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
        # the paper's count, which stops at the first exit, and the returns after an exit
        "first_exit_steps": metrics.steps_to_first_exit(result.in_sand, result.horizon),
        "reentries": metrics.sand_reentries(result.in_sand, result.horizon),
        "steps": result.horizon,
        "d_hat_mm": shaping_distance(batch.goals, result.final, h0),
        "tracking_error_mm": result.tracking_error * 1000.0,
    }


def sensor_rngs(seed: int, episodes: np.ndarray) -> list[np.random.Generator]:
    """The height source's generators of paired episodes ``episodes``: the same for every method."""
    return [np.random.default_rng([seed, int(k), HEIGHT_SOURCE_KEY]) for k in episodes]


def episode_batch(
    method: MethodSpec | str,
    goals: GoalSet,
    episodes: np.ndarray,
    seed: int,
    env_config: EnvConfig,
    specs: Sequence | None = None,
) -> EpisodeBatch:
    """The paired episodes ``episodes`` of an evaluation with ``seed``, as ``method`` gets them.

    ``specs`` are their draws from :func:`~sandshape.env.episodes.paired_episode`, when the
    caller has them already.
    """
    spec = method if isinstance(method, MethodSpec) else MethodSpec.parse(method)
    if specs is None:
        specs = [paired_episode(seed, int(k), len(goals), env_config) for k in episodes]
    placed = np.stack([placed_goal(goals, s, env_config) for s in specs])
    key = method_rng_key(spec.label)
    rngs = tuple(np.random.default_rng([seed, int(k), key]) for k in episodes)
    return EpisodeBatch(
        placed,
        goal_mask(placed, env_config.sand.h0),
        np.stack([s.ee_start for s in specs]),
        env_config,
        rngs,
    )


def run_episodes(
    method: MethodSpec | str,
    goals: GoalSet,
    episodes: np.ndarray,
    config: EvalConfig,
    env_config: EnvConfig,
) -> MethodResult:
    """Run ``method`` on the given paired episode indices as one batch."""
    start_time = time.perf_counter()
    spec = method if isinstance(method, MethodSpec) else MethodSpec.parse(method)
    specs = [paired_episode(config.seed, int(k), len(goals), env_config) for k in episodes]
    batch = episode_batch(spec, goals, episodes, config.seed, env_config, specs)
    placed = batch.goals
    if config.mismatch is None:
        result = rollout(make_strategy(spec), batch, sensor_rngs(config.seed, episodes))
    else:
        result = mismatched_rollout(
            make_strategy(spec), batch, episodes, config.seed, config.mismatch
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
    return MethodResult(spec.label, values, snapshots, elapsed)


#: What every job of a worker process shares (goals, configs), set once by :func:`_init_worker`
#: so that a job sent through the pool's pipe is only a method and its episode indices.
_WORKER_ARGS: tuple = ()

#: Seconds between the parent's checks for Ctrl-C while it waits on the workers.
_POLL_S = 0.1


def _init_worker(goals: GoalSet, config: EvalConfig, env_config: EnvConfig) -> None:
    # Ctrl-C reaches the whole process group: the parent alone handles it (and stops the
    # workers), so the user sees one line and no traceback per worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # discards one pending from start-up, too
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked by _sigint_deferred
    # Worker processes share the cores: one numba thread each avoids oversubscription.
    import numba

    numba.set_num_threads(1)
    # a worker's warning reaches the terminal as one line, as the parent's does
    warnings.showwarning = lambda message, *_, **__: print(f"warning: {message}", file=sys.stderr)
    global _WORKER_ARGS
    _WORKER_ARGS = (goals, config, env_config)


def _run_worker_job(spec: MethodSpec, episodes: np.ndarray) -> MethodResult:
    goals, config, env_config = _WORKER_ARGS
    return run_episodes(spec, goals, episodes, config, env_config)


@contextlib.contextmanager
def _sigint_deferred():
    """Hold Ctrl-C back while worker processes start: deferred, not lost.

    Two things are needed, because a signal sent to the process group goes to any one thread
    that does not block it:

    - SIGINT is blocked in the main thread, and the workers inherit that mask through fork and
      exec, so a Ctrl-C cannot interrupt them mid-import (each would print a traceback); they
      ignore SIGINT before they unblock it (:func:`_init_worker`).
    - The Python handler is replaced by one that only records the signal: with the main thread
      blocking it, the kernel hands a Ctrl-C to another thread (tqdm's monitor, say), and the
      main thread would then run the handler in the middle of starting a worker, before the
      pool has recorded that worker, which would outlive the evaluation.

    When the block lifts, a recorded or pending Ctrl-C raises ``KeyboardInterrupt`` with every
    worker registered, so the caller's clean-up stops them all. A SIGINT that the process was
    told to ignore (a background job of a script) stays ignored.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous_handler = signal.getsignal(signal.SIGINT)
    deferring = callable(previous_handler)
    if deferring:
        signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        if deferring:
            signal.signal(signal.SIGINT, previous_handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)  # a pending one arrives here
    if received:
        raise KeyboardInterrupt


def _result_when_done(future):
    """``future.result()``, waiting in short timed slices.

    An untimed wait can sleep through Ctrl-C: the kernel may hand the signal to another thread
    (tqdm's monitor, the pool's feeder), and then nothing wakes the main thread, whose Python
    handler only runs when it gets back to bytecode. A timed wait returns every ``_POLL_S``.
    """
    while True:
        done, _ = futures_wait([future], timeout=_POLL_S)
        if done:
            return future.result()


def _run_in_pool(jobs, workers: int, goals, config, env_config, collect) -> None:
    """Run jobs on ``workers`` processes, at most two per worker in flight, results in order.

    The goals and configs travel once, to each worker at its start; a job is a method and its
    episode indices, so the pool's pipe never fills and a bounded window keeps memory flat
    however many episodes there are. On Ctrl-C the workers are killed at once.
    """
    pool = ProcessPoolExecutor(
        workers,
        mp_context=get_context("spawn"),
        initializer=_init_worker,
        initargs=(goals, config, env_config),
    )
    pending: deque = deque()
    todo = iter(jobs)

    def submit_window() -> None:
        while len(pending) < 2 * workers:
            job = next(todo, None)
            if job is None:
                return
            spec, part = job
            pending.append((spec.label, len(part), pool.submit(_run_worker_job, spec, part)))

    try:
        # The first submissions start the workers (see _sigint_deferred).
        with _sigint_deferred():
            submit_window()
        while True:
            submit_window()
            if not pending:
                break
            name, size, future = pending.popleft()
            collect(name, size, _result_when_done(future))
    except BaseException:
        for process in list(getattr(pool, "_processes", {}).values()):
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def evaluate(
    methods: str | MethodSpec | Sequence[str | MethodSpec],
    goals: GoalSet,
    config: EvalConfig | None = None,
    env_config: EnvConfig | None = None,
    progress: bool = False,
) -> Evaluation:
    """Evaluate methods on the same paired episodes.

    Parameters
    ----------
    methods : str, MethodSpec or a sequence of them
        Methods (see :func:`~sandshape.evaluate.methods.parse_methods` for the text form, e.g.
        ``"bcpp,rand"`` or ``"bcpp:tool_depth=lowest;rl:policy.zip"``); the first is the
        reference of the tests. Results are keyed by each method's ``label``.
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

    specs = parse_methods(methods)
    check_methods(specs)  # a bad option fails here, before any episode runs
    config = config or EvalConfig()
    env_config = env_config or EnvConfig(sand=sand_config_for(goals))
    check_goals(goals, env_config)
    HEIGHT_SOURCES.load(env_config.height_source)  # not installed -> one error, before any work
    EMBODIMENTS.load(env_config.robot)
    chunk = min(config.batch_size, -(-config.episodes // config.workers))
    chunks = [
        np.arange(s, min(s + chunk, config.episodes)) for s in range(0, config.episodes, chunk)
    ]
    names = [spec.label for spec in specs]
    jobs = [(spec, part) for spec in specs for part in chunks]
    started = time.perf_counter()
    parts: dict[str, list[MethodResult]] = {name: [] for name in names}
    bar = tqdm(
        total=config.episodes * len(names), unit="episode", disable=not progress, desc="evaluating"
    )

    def collect(name: str, size: int, result: MethodResult) -> None:
        parts[name].append(result)
        bar.update(size)

    try:
        if config.workers == 1:
            for spec, part in jobs:
                collect(spec.label, len(part), run_episodes(spec, goals, part, config, env_config))
        else:
            workers = min(config.workers, len(jobs), os.cpu_count() or 1)
            _run_in_pool(jobs, workers, goals, config, env_config, collect)
    finally:
        bar.close()
    results = {name: MethodResult.concatenate(parts[name]) for name in names}
    return Evaluation(
        names,
        results,
        config,
        np.asarray(goals.families),
        time.perf_counter() - started,
        env_config,
    )
