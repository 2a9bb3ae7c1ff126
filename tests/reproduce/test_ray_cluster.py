"""sandshape on a real two-node Ray cluster on this machine, bound to the loopback address only.

One cluster for the module (``ray start`` twice: a head and a second node, one CPU each, see
``tests/ray_cluster.py``): ``evaluate --backend ray --address`` against the serial run episode
for episode, then a tiny ``reproduce --address`` study, stopped with Ctrl-C once a trial has
finished and run again to its end, whose trials ran on both nodes. The cluster is stopped at
the end, on failure too, and none of its processes may outlive that.
"""

from __future__ import annotations

import csv
import ipaddress
import json
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from process_helpers import live_processes, start_sandshape
from ray_cluster import RAY_ENV, listening_addresses, start_cluster

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="reads Linux's /proc"),
]

#: A study of three trials (two run at once, one per node) of 128 steps each, its warm start
#: scaled to that budget (four demonstrations, the cloning and critic steps of its updates),
#: two paired test episodes.
STUDY = ["--variants", "TQC,SAC,TD3", "--seeds", "0", "--budget", "128", "--episodes", "2"]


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


def _wait_for(folder: Path, pattern: str, process: subprocess.Popen, limit_s: float) -> None:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"the study ended ({process.returncode}) before a trial finished")
        if any(folder.glob(pattern)):
            return
        time.sleep(0.2)
    os.killpg(process.pid, signal.SIGKILL)
    pytest.fail(f"no {folder / pattern} within {limit_s} s")


def test_a_study_on_the_cluster_survives_ctrl_c_resumes_and_uses_both_nodes(cluster, tmp_path):
    out = tmp_path / "study"
    args = ["reproduce", "--out", str(out), "--address", cluster.address, *STUDY]
    process = start_sandshape(args, **RAY_ENV)
    runs = out / "runs" / "128"
    _wait_for(runs, "*/test_episodes_2_seed0.json", process, limit_s=400)
    finished = {p.parent.name: p.stat().st_mtime_ns for p in runs.glob("*/test_episodes_*.json")}
    os.killpg(process.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group
    try:
        _, err = process.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        pytest.fail("the study did not stop within 120 s of Ctrl-C")
    err = err.decode()
    assert process.returncode == 130, err[-3000:]
    assert "interrupted, saved" in err and "Traceback" not in err, err[-3000:]
    assert not (out / "study.json").exists()
    experiments = list((out / "tune").glob("study-*"))
    assert len(experiments) == 1 and list(experiments[0].glob("experiment_state-*.json"))
    # the command's own processes are gone (the cluster's trials stop on the cluster)
    assert not [p for p, (_, sid, _) in live_processes().items() if sid == process.pid]

    again = _run(args, timeout_s=400)
    assert again.returncode == 0, again.stderr[-3000:]
    study = json.loads((out / "study.json").read_text())
    assert set(study["trials"]) == {"DELTA-HP-s0", "SAC-s0", "TD3-s0"}
    for trial_id, mtime in finished.items():  # resumed: a finished trial did not run again
        assert (runs / trial_id / "test_episodes_2_seed0.json").stat().st_mtime_ns == mtime
    # the trials ran on both nodes of the cluster, and the study records them
    nodes = {node["id"] for node in study["nodes"]}
    assert len(nodes) == 2 and {node["ip"] for node in study["nodes"]} == {"127.0.0.1"}
    assert {trial["node"]["id"] for trial in study["trials"].values()} == nodes
    assert study["cpus"] == 2
