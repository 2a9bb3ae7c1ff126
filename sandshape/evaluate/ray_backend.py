"""Ray as an optional engine, and the harness's Ray backend.

:func:`require_ray` is the one import check (with an install hint), :func:`ray_session` starts
(and stops) a local Ray instance unless one is running or an address names a cluster; both
serve ``sandshape evaluate --backend ray`` and ``sandshape reproduce`` (Ray Tune).

A local instance listens on 127.0.0.1 only. A cluster named by an address must answer a TCP
connection within :data:`CONNECT_TIMEOUT_S` (Ray itself retries for minutes, printing a warning
every few seconds). A cluster on this machine whose nodes run on the loopback address
(``ray start --node-ip-address=127.0.0.1``, listening on loopback only) is joined as a loopback
node (see :func:`_loopback_node`). Ctrl-C and SIGTERM are held back while Ray starts and acted
on as soon as it has (Ray replaces the SIGTERM handler with one that exits with code 15
mid-start, leaving its agents running); the instance is then stopped and every process it
started is gone.

:func:`run_on_ray` runs the episode chunks of an evaluation as Ray tasks: each runs
:func:`~sandshape.evaluate.chunks.run_episodes` on one method and one chunk of episode indices,
exactly as the serial run does, so the per-episode results are the same. The goals and configs
go to the object store once; a task's arguments are a method spec and its indices. A policy file
(``rl:PATH``) must be readable at the same path on every node.
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from types import ModuleType

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes.methods import MethodSpec
from sandshape.errors import (
    ClusterError,
    ConfigError,
    DependencyError,
    SandshapeError,
    Terminated,
    install_hint,
)
from sandshape.evaluate.chunks import run_episodes
from sandshape.goals import GoalSet

#: What the error line tells a user without Ray to run.
RAY_INSTALL = install_hint("ray")


def require_ray() -> ModuleType:
    """The ``ray`` module with Ray Tune, or one DependencyError line saying how to install it."""
    try:
        import ray
        import ray.tune  # noqa: F401  (the extra installs both; a bare ray lacks Tune's deps)
    except ImportError:
        raise DependencyError(
            f"this needs Ray (Ray Tune), which is not installed: {RAY_INSTALL}"
        ) from None
    return ray


#: Seconds a Ray cluster named by an address has to accept a connection.
CONNECT_TIMEOUT_S = 10.0


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse an address that is not ``HOST:PORT`` (``ray://`` allowed) or does not accept a
    TCP connection within ``timeout_s``; ``auto`` (Ray finds a local cluster) is left to Ray.

    Raises
    ------
    ConfigError
        For an address that is not ``HOST:PORT``.
    ClusterError
        When nothing answers there in time.
    """
    if address.strip().lower() == "auto":
        return
    host, sep, port = address.strip().split("://", 1)[-1].rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--address must be HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        reason = "no answer" if isinstance(err, TimeoutError) else (err.strerror or str(err))
        raise ClusterError(
            f"cannot reach the Ray cluster at {address}: {reason} (waited at most "
            f"{timeout_s:g} s); is it running, and is the address the head node's?"
        ) from None


def _split_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of ``HOST:PORT`` or ``ray://HOST:PORT`` (checked by the caller)."""
    host, _, port = address.strip().split("://", 1)[-1].rpartition(":")
    return host.strip("[]"), int(port)


def _is_loopback(host: str) -> bool:
    """Whether ``host`` (a name or an address) is this machine's loopback address."""
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def _answers(host: str, port: int, timeout_s: float = 2.0) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def loopback_cluster(ray: ModuleType, address: str) -> bool:
    """Whether ``address`` names a cluster on this machine that listens on loopback only.

    Ray replaces a loopback host in an address by this machine's network address (so that a
    cluster started as ``ray start --head`` answers other machines too); a cluster whose nodes
    run on 127.0.0.1 does not answer there, only on loopback.
    """
    if "://" in address or address.strip().lower() == "auto":
        return False  # Ray Client, or Ray's own lookup of a running cluster
    host, port = _split_address(address)
    if not _is_loopback(host):
        return False
    own = ray.util.get_node_ip_address()  # what Ray would connect to instead
    return not _is_loopback(own) and not _answers(own, port)


@contextlib.contextmanager
def _loopback_node(ray: ModuleType, on: bool) -> Iterator[None]:
    """While ``ray.init`` runs, make this process a node on the loopback address.

    Ray on Linux resolves a loopback address (of a cluster to join, or the ``_node_ip_address``
    of a new instance) to this machine's network address: a new instance then listens on every
    interface, and a cluster on loopback cannot be joined (``ray.init`` waits for minutes). Its
    switch for machines whose nodes run on loopback (its default on macOS and Windows) is
    ``ray_constants.ENABLE_RAY_CLUSTER``, read at every address lookup; it is off here only
    while ``ray.init`` runs, after which this process's node (127.0.0.1) answers the lookups.
    """
    constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
    if not on or constants is None or not hasattr(constants, "ENABLE_RAY_CLUSTER"):
        yield
        return
    before = constants.ENABLE_RAY_CLUSTER
    constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        constants.ENABLE_RAY_CLUSTER = before


def _process_table() -> dict[int, tuple[int, str]]:
    """``pid -> (parent pid, start time)`` of every process (Linux ``/proc``; empty elsewhere)."""
    table = {}
    with contextlib.suppress(OSError):
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            try:
                with open(f"/proc/{entry.name}/stat", encoding="ascii", errors="replace") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if fields[0] != "Z":  # zombies are gone already
                table[int(entry.name)] = (int(fields[1]), fields[19])
    return table


def _own_descendants() -> list[tuple[int, str]]:
    """``(pid, start time)`` of this process's descendants, to stop what Ray started."""
    table = _process_table()
    found, frontier = [], [os.getpid()]
    while frontier:
        parent = frontier.pop()
        for pid, (ppid, start) in table.items():
            if ppid == parent:
                found.append((pid, start))
                frontier.append(pid)
    return found


def _stop(ray: ModuleType, started: list[tuple[int, str]], local: bool) -> None:
    """``ray.shutdown()``; for a local instance, then kill whatever of ``started`` or this
    process's descendants still runs (Ray's agents outlive a raylet that died mid-start). A
    pid is killed only while its start time is the one recorded (never a reused pid)."""
    with contextlib.suppress(Exception):
        ray.shutdown()
    if not local:
        return
    table = _process_table()
    for pid, start in started + _own_descendants():
        if table.get(pid, (None, None))[1] == start:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


@contextlib.contextmanager
def _signals_held() -> Iterator[list[int]]:
    """Record SIGINT and SIGTERM instead of acting on them (main thread only); the previous
    handlers come back at the end, also over the one ``ray.init`` installs."""
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    previous = {n: signal.getsignal(n) for n in (signal.SIGINT, signal.SIGTERM)}
    for number, handler in previous.items():
        if callable(handler):  # one ignored (a background job) stays ignored
            signal.signal(number, lambda signum, frame: received.append(signum))
    try:
        yield received
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)


def _raise_received(received: list[int]) -> None:
    if signal.SIGTERM in received:
        raise Terminated
    if received:
        raise KeyboardInterrupt


@contextlib.contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Yield ``ray``, initialised.

    Parameters
    ----------
    address : str, optional
        A running cluster to join (``ray://host:10001`` or ``host:6379``, or ``auto``); None
        starts a local instance (unless this process already has one) and stops it afterwards.
    num_cpus : int, optional
        CPUs of a local instance (default: all cores); ignored when joining a cluster.
    """
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    # no usage report (and no network call) from a library run
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    options = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    if address:
        check_reachable(address)
        loopback = loopback_cluster(ray, address)
    else:  # "local": a new instance, never one that another command started on this machine
        options.update(address="local", num_cpus=num_cpus, _node_ip_address="127.0.0.1")
        loopback = True
    with _signals_held() as received, _loopback_node(ray, loopback):
        try:
            ray.init(**({"address": address} if address else {}), **options)
        except SystemExit as done:  # Ray's own SIGTERM handler, while it started
            _stop(ray, [], local=not address)
            if done.code == signal.SIGTERM:
                raise Terminated from None
            raise
        except BaseException as err:
            _stop(ray, [], local=not address)
            _raise_received(received)  # a Ctrl-C or SIGTERM while it failed: that, first
            if isinstance(err, Exception) and not isinstance(err, SandshapeError):
                # e.g. "The current node timed out during startup" on a loaded machine
                where = f"the Ray cluster at {address}" if address else "a local Ray instance"
                reason = (str(err).strip().splitlines() or [type(err).__name__])[0]
                raise ClusterError(f"could not start or join {where}: {reason}") from None
            raise
    started = _own_descendants() if not address else []
    terminated: list[int] = []
    previous = None
    if threading.current_thread() is threading.main_thread():
        # Ray turns any exception raised by a signal handler inside ray.get into a
        # KeyboardInterrupt: SIGTERM is remembered here, so that it still ends as SIGTERM
        def on_sigterm(signum, frame):
            terminated.append(signum)
            raise Terminated

        previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        _raise_received(received)  # a Ctrl-C or SIGTERM held back while Ray started
        yield ray
    except KeyboardInterrupt as stopped:
        if terminated and not isinstance(stopped, Terminated):
            raise Terminated from None
        raise
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        _stop(ray, started, local=not address)


def _episode_task(shared: tuple, spec: MethodSpec, part: np.ndarray):
    import numba

    numba.set_num_threads(1)  # one task per CPU: no oversubscription
    goals, config, env_config = shared
    return run_episodes(spec, goals, part, config, env_config)


def run_on_ray(
    jobs: Sequence[tuple[MethodSpec, np.ndarray]],
    goals: GoalSet,
    config,
    env_config: EnvConfig,
    collect: Callable,
) -> None:
    """Run ``(method, episode indices)`` jobs as Ray tasks; ``collect(label, size, result)``
    in the jobs' order. On Ctrl-C (or any error) the outstanding tasks are cancelled."""
    num_cpus = config.workers if config.workers > 1 else None
    with ray_session(config.address, num_cpus) as ray:
        task = ray.remote(num_cpus=1)(_episode_task)
        shared = ray.put((goals, config, env_config))
        pending = [(spec.label, len(part), task.remote(shared, spec, part)) for spec, part in jobs]
        try:
            for label, size, ref in pending:
                try:
                    result = ray.get(ref)
                except ray.exceptions.RayTaskError as err:
                    # a user error inside a task (a bad policy file): its own one line
                    cause = getattr(err, "cause", None)
                    raise (cause if isinstance(cause, Exception) else err) from None
                collect(label, size, result)
        except BaseException:
            for _, _, ref in pending:
                ray.cancel(ref, force=True)
            raise
