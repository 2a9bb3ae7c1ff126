"""``evaluate --backend ray``: the episodes as Ray tasks, the same results as the serial run."""

from __future__ import annotations

import numpy as np
import pytest

from sandshape.evaluate import EvalConfig, evaluate


@pytest.mark.slow
def test_ray_backend_equals_the_serial_run_episode_for_episode(small_goals, local_ray):
    serial = evaluate(["bcpp", "rand"], small_goals, EvalConfig(episodes=6, batch_size=2))
    on_ray = evaluate(
        ["bcpp", "rand"], small_goals, EvalConfig(episodes=6, batch_size=2, backend="ray")
    )
    assert on_ray.methods == serial.methods
    for method in serial.methods:
        mine, theirs = on_ray.results[method].values, serial.results[method].values
        assert set(mine) == set(theirs)
        for key in theirs:
            if key != "runtime_s":  # a timing
                np.testing.assert_array_equal(mine[key], theirs[key], err_msg=f"{method} {key}")


def test_unknown_backend_is_a_config_error():
    from sandshape.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown backend 'spark'"):
        EvalConfig(backend="spark")


def test_a_cluster_answering_on_loopback_only_is_joined_as_a_loopback_node():
    """Ray turns 127.0.0.1 into this machine's network address; a cluster listening on
    loopback only (its nodes on 127.0.0.1) is joined as a loopback node instead."""
    import ipaddress
    import socket

    ray = pytest.importorskip("ray")
    from sandshape.evaluate.ray_backend import _loopback_node, loopback_cluster

    own = ray.util.get_node_ip_address()  # where Ray would connect instead
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        wanted = not ipaddress.ip_address(own).is_loopback  # else Ray keeps 127.0.0.1 anyway
        assert loopback_cluster(ray, f"127.0.0.1:{port}") is wanted
        assert loopback_cluster(ray, f"localhost:{port}") is wanted
    with socket.socket() as server:  # a cluster listening on every interface: Ray's own way
        server.bind(("0.0.0.0", 0))
        server.listen()
        assert not loopback_cluster(ray, f"127.0.0.1:{server.getsockname()[1]}")
    # another machine, Ray Client and Ray's own lookup are left to Ray (no connection made)
    for address in ("192.0.2.77:6379", "ray://127.0.0.1:10001", "auto"):
        assert not loopback_cluster(ray, address)
    constants = ray._private.ray_constants
    before = constants.ENABLE_RAY_CLUSTER
    with _loopback_node(ray, True):
        if not ray.is_initialized():  # afterwards the node's own address answers
            assert ray.util.get_node_ip_address() == "127.0.0.1"
    assert before is constants.ENABLE_RAY_CLUSTER


def test_ray_failing_to_start_is_one_error_line(monkeypatch):
    """Ray's own start-up errors (its raylet timing out on a loaded machine) were a traceback;
    what a failed start left is stopped first."""
    ray = pytest.importorskip("ray")
    from sandshape.errors import ClusterError
    from sandshape.evaluate import ray_backend

    def timed_out(**options):
        raise Exception(
            "The current node timed out during startup. This could happen because some of "
            "the raylet failed to startup or the GCS has become overloaded."
        )

    stopped = []
    # as if no instance ran in this process (another test's may); the clean-up is recorded,
    # not done: it would kill every process this one started
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", timed_out)
    monkeypatch.setattr(ray_backend, "_stop", lambda ray, started, local: stopped.append(local))
    wanted = "^could not start or join a local Ray instance: The current node timed out during"
    with pytest.raises(ClusterError, match=wanted), ray_backend.ray_session(num_cpus=1):
        pass
    assert stopped == [True]
