"""A real two-node Ray cluster on this machine, on the loopback address only, for the tests.

Both nodes are started with ``ray start`` (a head and a second node joining it), one CPU each,
each ``ray start`` as a session of its own: every process a node starts (GCS, raylet, agents,
workers) belongs to that session, so :meth:`LoopbackCluster.stop` stops exactly the cluster's
processes (``ray stop`` would stop every Ray process of this user on the machine).

On Linux ``ray start --node-ip-address=127.0.0.1`` turns 127.0.0.1 into the machine's network
address (so that other machines can reach the node) and its servers then listen on every
interface; :data:`RAY_START` is ``ray start`` with that translation left out, so each node runs
on 127.0.0.1 and listens there only (what :func:`listening_addresses` checks).
"""

from __future__ import annotations

import contextlib
import ipaddress
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from process_helpers import live_processes

#: ``python -c RAY_START start ...`` runs ``ray start ...`` keeping a loopback node address.
RAY_START = (
    "import sys\n"
    "import ray._private.services as services\n"
    "services.resolve_ip_for_localhost = lambda host: host\n"
    "from ray.scripts.scripts import main\n"
    "sys.argv = ['ray', *sys.argv[1:]]\n"
    "main()\n"
)

#: What every process of the cluster (and every command joining it) gets: no usage report.
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _ray_start(args: list[str], log: Path) -> subprocess.Popen:
    with log.open("wb") as out:
        return subprocess.Popen(
            [sys.executable, "-c", RAY_START, "start", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=dict(os.environ, **RAY_ENV),
            start_new_session=True,
        )


def _node_args(root: Path, name: str) -> list[str]:
    """The options of one node: loopback, one CPU, its own temp dir and agent ports."""
    return [
        "--node-ip-address=127.0.0.1",
        "--num-cpus=1",
        f"--temp-dir={root / name}",
        f"--dashboard-agent-listen-port={free_port()}",
        f"--metrics-export-port={free_port()}",
        "--disable-usage-stats",
        "--log-style=record",
    ]


@dataclass
class LoopbackCluster:
    """A head node and a second node, one CPU each, on 127.0.0.1."""

    root: Path
    address: str = ""
    sessions: list[int] = field(default_factory=list)

    def start(self, timeout_s: float = 600.0) -> None:
        port = free_port()
        self.address = f"127.0.0.1:{port}"
        head = [
            "--head",
            f"--port={port}",
            "--include-dashboard=false",
            f"--dashboard-port={free_port()}",
            f"--ray-client-server-port={free_port()}",
        ]
        nodes = [(head, "head"), ([f"--address={self.address}"], "node")]
        for args, name in nodes:
            starter = _ray_start([*args, *_node_args(self.root, name)], self.root / f"{name}.log")
            self.sessions.append(starter.pid)  # its session id: what its daemons keep
            try:
                code = starter.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                starter.kill()
                code = None
            if code != 0:
                log = (self.root / f"{name}.log").read_text(errors="replace")[-3000:]
                raise RuntimeError(f"ray start of the {name} ended with {code}:\n{log}")

    def processes(self) -> dict[int, str]:
        """``pid -> command line`` of every live process of the cluster."""
        return {
            pid: command
            for pid, (_, sid, command) in live_processes().items()
            if sid in self.sessions
        }

    def stop(self, wait_s: float = 10.0) -> dict[int, str]:
        """SIGTERM to every process of the cluster, SIGKILL to those left after ``wait_s``;
        returns those that needed SIGKILL."""
        for pid in self.processes():
            _signal(pid, signal.SIGTERM)
        deadline = time.monotonic() + wait_s
        while self.processes() and time.monotonic() < deadline:
            time.sleep(0.2)
        stubborn = self.processes()
        for pid in stubborn:
            _signal(pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while self.processes() and time.monotonic() < deadline:
            time.sleep(0.2)
        return stubborn


def _signal(pid: int, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signum)


def start_cluster() -> LoopbackCluster:
    """A started :class:`LoopbackCluster` in a fresh short temp dir (Ray's socket paths must
    stay under 108 characters); stopped again if it does not start."""
    cluster = LoopbackCluster(Path(tempfile.mkdtemp(prefix="ssray-", dir="/tmp")))
    try:
        cluster.start()
    except BaseException:
        cluster.stop()
        shutil.rmtree(cluster.root, ignore_errors=True)
        raise
    return cluster


def _socket_inodes(pid: int) -> set[str]:
    inodes = set()
    try:
        for fd in os.scandir(f"/proc/{pid}/fd"):
            try:
                target = os.readlink(fd.path)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        pass
    return inodes


def _address(hex_address: str) -> str:
    """``/proc/net/tcp``'s ``HEXIP:HEXPORT`` as an IP address (IPv4 or IPv6)."""
    raw = bytes.fromhex(hex_address.split(":")[0])
    # the kernel writes each 32-bit word in host (little-endian) order
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    address = ipaddress.ip_address(words)
    mapped = getattr(address, "ipv4_mapped", None)
    return str(mapped or address)


def listening_addresses(pids) -> dict[str, set[int]]:
    """``address -> pids`` of the TCP sockets that processes ``pids`` listen on (Linux)."""
    owner = {inode: pid for pid in pids for inode in _socket_inodes(pid)}
    found: dict[str, set[int]] = {}
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in owner:  # state LISTEN
                found.setdefault(_address(fields[1]), set()).add(owner[fields[9]])
    return found
