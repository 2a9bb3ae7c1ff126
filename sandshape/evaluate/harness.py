"""Paired evaluation: episode k has the same goal, placement and start for every method."""

from __future__ import annotations

import contextlib
import functools
import os
import signal
import threading
import time
import warnings
from collections import deque
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.episodes import check_goals
from sandshape.env.registries import EMBODIMENTS, HEIGHT_SOURCES
from sandshape.episodes.methods import MethodSpec, check_methods, parse_methods
from sandshape.episodes.metrics import METRICS
from sandshape.errors import Terminated, one_line_warnings
from sandshape.evaluate.chunks import EvalConfig, MethodResult, run_episodes
from sandshape.evaluate.ray_backend import require_ray, run_on_ray
from sandshape.goals import GoalSet, sand_config_for


@dataclass
class Evaluation:
    """All methods' results of one evaluation."""

    methods: list[str]
    results: dict[str, MethodResult]
    config: EvalConfig
    families: np.ndarray
    wall_time_s: float
    env_config: EnvConfig | None = None


#: Options that make a method privileged: it reads what no other method is given.
PRIVILEGED_OPTIONS = {"oracle": "oracle"}


def display_name(method: str) -> str:
    """How a method is shown in tables and plots: ``BCPP``, ``BCPP:TOOL_DEPTH=LOWEST``, a
    privileged variant named as such, ``mpc:oracle=true`` -> ``MPC (oracle)``, a planner on
    another sand model, ``mpc:model=v2`` -> ``MPC (plans on v2)``, a policy by
    what it is (:func:`policy_kind`): ``rl`` (the shipped policy) -> ``DAgger (imitates oracle
    MPC)``, ``rl:path=runs/a/policy.safetensors`` -> ``RL (TD3) POLICY.SAFETENSORS`` for a TD3
    policy, and a policy file that cannot be read by its name, ``RL:POLICY.SAFETENSORS``."""
    spec = MethodSpec.parse(method)
    marks = [
        PRIVILEGED_OPTIONS[key]
        for key, value in spec.options
        if key in PRIVILEGED_OPTIONS and value.strip().lower() in ("true", "1", "yes", "on")
    ]
    # a planner's own sand model, where it is not the nominal one: "MPC (plans on v2)"
    model = dict(spec.options).get("model", "nominal").strip().lower()
    if spec.name == "mpc" and model != "nominal":
        marks.append(f"plans on {model}")
    # a policy file is named by its file name: its folders would crowd the table out
    rest = tuple(
        (k, Path(v).name if k == "path" else v)
        for k, v in spec.options
        if k not in PRIVILEGED_OPTIONS and not (spec.name == "mpc" and k == "model")
    )
    kind = policy_kind(dict(spec.options).get("path")) if spec.name == "rl" else None
    if kind is not None:
        options = ",".join(f"{k}={v}" if k != "path" else v for k, v in rest)
        return kind + (f" {options.upper()}" if options else "")
    text = MethodSpec(spec.name, rest).label.upper()
    return text + "".join(f" ({mark})" for mark in marks)


@functools.lru_cache(maxsize=64)
def policy_kind(path: str | None) -> str | None:
    """What a policy file is, from its header: ``DAgger (imitates <teacher>)`` for a policy
    cloned by DAgger (its teacher from the training command it records), ``RL (TD3)`` and the
    like for reinforcement learning; None when the file cannot be read. ``path`` None: the
    shipped default policy."""
    import shlex

    from sandshape.policy.file import read_header
    from sandshape.policy.shipped import DEFAULT_POLICY, policy_path

    try:
        header = read_header(DEFAULT_POLICY if path is None else policy_path(path))
    except Exception:  # any unreadable file: named by its file name instead
        return None
    algo = str(header.get("algo", ""))
    if algo != "dagger":
        return f"RL ({algo.upper()})" if algo else None
    provenance = header.get("provenance")
    command = provenance.get("command", "") if isinstance(provenance, dict) else ""
    words = shlex.split(command) if isinstance(command, str) else []
    teacher = words[words.index("--teacher") + 1] if "--teacher" in words[:-1] else None
    if teacher is None:
        return "DAgger"
    # the teacher's name and whether it read the true state; its tuning would crowd the table
    name = MethodSpec.parse(teacher).name.upper()
    oracle = display_name(teacher).endswith(" (oracle)")
    return f"DAgger (imitates {'oracle ' if oracle else ''}{name})"


def scored(values: dict[str, np.ndarray], metric: str) -> np.ndarray:
    """Which episodes count in ``metric``'s summary, ``(B,)`` bool: every one, but for a cost
    (steps, path, time; :attr:`~sandshape.episodes.metrics.Metric.cost`) only those that did
    not fail, since a failed episode's small cost is no achievement."""
    ok = np.ones(len(values["episode"]), dtype=bool)
    if METRICS[metric].cost and "failed_pct" in values:
        ok &= values["failed_pct"] == 0
    return ok


def pooled_values(evaluations: Sequence[Evaluation], method: str, key: str) -> np.ndarray:
    """``(E,)`` one per-episode value of ``method`` over the episodes of every evaluation (one
    per evaluation seed), in order."""
    return np.concatenate([np.asarray(e.results[method].values[key]) for e in evaluations])


def family_of_episodes(evaluation: Evaluation) -> np.ndarray:
    """Goal family of every episode (the same for every method)."""
    first = evaluation.results[evaluation.methods[0]]
    return evaluation.families[first.values["goal_index"]]


#: What every job of a worker process shares (goals, configs), set once by :func:`_init_worker`
#: so that a job sent through the pool's pipe is only a method and its episode indices.
_WORKER_ARGS: tuple = ()

#: Signals the parent holds back while workers start, and that the workers leave to it.
_DEFERRED = {signal.SIGINT, signal.SIGTERM}

#: Seconds between the parent's checks for Ctrl-C while it waits on the workers.
_POLL_S = 0.1


def _init_worker(goals: GoalSet, config: EvalConfig, env_config: EnvConfig) -> None:
    # Ctrl-C reaches the whole process group: the parent alone handles it (and stops the
    # workers), so the user sees one line and no traceback per worker.
    # SIGTERM likewise: the parent turns it into the same clean-up and kills the workers.
    for signum in _DEFERRED:
        signal.signal(signum, signal.SIG_IGN)  # discards one pending from start-up, too
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _DEFERRED)  # blocked by _sigint_deferred
    # Worker processes share the cores: one numba thread each avoids oversubscription.
    import numba

    numba.set_num_threads(1)
    # a worker's warning reaches the terminal as one line, as the parent's does
    warnings.showwarning = one_line_warnings()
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
    told to ignore (a background job of a script) stays ignored. SIGTERM is held back the same
    way and then raises :class:`~sandshape.errors.Terminated`.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {signum: signal.getsignal(signum) for signum in _DEFERRED}
    deferred = [signum for signum, handler in previous.items() if callable(handler)]
    for signum in deferred:
        signal.signal(signum, lambda signum, frame: received.append(signum))
    previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        for signum in deferred:
            signal.signal(signum, previous[signum])
        signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)  # a pending one arrives here
    if signal.SIGTERM in received:
        raise Terminated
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
        _raise_pending()


def _raise_pending() -> None:
    """Act on a SIGINT or SIGTERM that waits, undelivered, because every thread blocks it.

    The pool's threads start inside :func:`_sigint_deferred` and keep its mask for life; a
    signal sent to the process while the main thread blocks it too (start-up, or a handler
    that raised before the mask came back) would otherwise wait for ever.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    pending = signal.sigpending() & _DEFERRED
    if pending:  # delivered on unblocking: the handler (KeyboardInterrupt, Terminated) raises
        signal.pthread_sigmask(signal.SIG_UNBLOCK, pending)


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
        Methods (see :func:`~sandshape.episodes.methods.parse_methods` for the text form, e.g.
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
    if config.backend == "ray":
        require_ray()  # not installed -> one line saying how, before any work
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
        if config.backend == "ray":
            run_on_ray(jobs, goals, config, env_config, collect)
        elif config.workers == 1:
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
