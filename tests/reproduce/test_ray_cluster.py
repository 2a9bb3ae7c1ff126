"""sandshape on a real two-node Ray cluster on this machine, bound to the loopback address only.

One cluster for the module (``ray start`` twice: a head and a second node, one CPU each, see
``tests/ray_cluster.py``): every listening socket of the cluster is on loopback, and
``evaluate --backend ray --address`` equals the serial run episode for episode. The cluster is
stopped at the end, on failure too, and none of its processes may outlive that.
"""

from __future__ import annotations

import csv
import ipaddress
import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest
from process_helpers import start_sandshape
from ray_cluster import RAY_ENV, listening_addresses, start_cluster

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc"),
]


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("ray")
    started = start_cluster()
    try:
        yield started
    finally:
        started.stop()  # SIGTERM, then SIGKILL for what is left after 10 s (as ray stop)
        left = started.processes()
        shutil.rmtree(started.root, ignore_errors=True)
        # every process of the cluster is gone: no GCS, raylet, agent or worker left
        assert not left, f"cluster processes left running: {sorted(set(left.values()))}"


def _run(args: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    process = start_sandshape(args, **RAY_ENV)
    try:
        out, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"{args[0]} still running after {timeout_s} s:\n{err.decode()[-3000:]}")
    return subprocess.CompletedProcess(args, process.returncode, out.decode(), err.decode())


def test_the_cluster_has_two_nodes_listening_on_loopback_only(cluster):
    processes = cluster.processes()
    assert sum("raylet" in c.split()[0] for c in processes.values()) == 2  # two nodes
    listening = listening_addresses(processes)
    assert listening, "no cluster process listens"
    wide = {a: p for a, p in listening.items() if not ipaddress.ip_address(a).is_loopback}
    assert not wide, {a: [processes[p][:80] for p in pids] for a, pids in wide.items()}


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in row.items() if k != "runtime_s"} for row in csv.DictReader(f)]


def test_evaluate_on_the_cluster_equals_the_serial_run_episode_for_episode(cluster, tmp_path):
    common = ["--method", "bcpp,rand", "--episodes", "4", "--batch-size", "1", "--no-progress"]
    outputs = {}
    for name, extra in (("ray", ["--backend", "ray", "--address", cluster.address]),
                        ("serial", [])):  # fmt: skip
        json_path, csv_path = tmp_path / f"{name}.json", tmp_path / f"{name}.csv"
        done = _run(["evaluate", *common, *extra, "--json", str(json_path), "--csv", str(csv_path)],
                    timeout_s=300)  # fmt: skip
        assert done.returncode == 0, done.stderr[-3000:]
        outputs[name] = json.loads(json_path.read_text()), _rows(csv_path)
    (on_ray, ray_rows), (serial, serial_rows) = outputs["ray"], outputs["serial"]
    assert len(ray_rows) == 8 and ray_rows == serial_rows  # every metric of every episode
    assert on_ray["config"]["address"] == cluster.address
    for key in ("methods", "episodes", "summary", "per_family", "intervals", "families"):
        assert on_ray[key] == serial[key], key
