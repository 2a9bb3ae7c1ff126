"""The servoJ example against a recording stand-in for ur_rtde: TCP and payload, the start
check and its confirmation, protective stops, servoStop, and the look-ahead waited out."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from sandshape.robot.config import TOOL_MASS
from sandshape.robot.trajectory import plan_trajectory

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "ur_rtde_servoj.py"


def _example():
    spec = importlib.util.spec_from_file_location("ur_rtde_servoj", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class FakeArm:
    """Both ur_rtde interfaces: records every call; stops after ``stop_after`` servoJ calls."""

    def __init__(self, q, stop_after=None):
        self.q, self.calls, self.stop_after = np.asarray(q, dtype=float), [], stop_after

    def __getattr__(self, name):
        def record(*args):
            self.calls.append((name, args))
            if name in ("moveJ", "servoJ"):
                self.q = np.asarray(args[0])
            return 0.0

        return record

    def getActualQ(self):  # noqa: N802 (ur_rtde's name)
        return self.q.tolist()

    def isProtectiveStopped(self):  # noqa: N802
        servo = sum(name == "servoJ" for name, _ in self.calls)
        return self.stop_after is not None and servo >= self.stop_after

    def isEmergencyStopped(self):  # noqa: N802
        return False

    def names(self):
        return [name for name, _ in self.calls]


@pytest.fixture(scope="module")
def traj():
    return plan_trajectory(np.array([[0.16, 0.16, 0.08], [0.18, 0.16, 0.07]]))


def test_stream_sets_tcp_and_payload_confirms_and_waits_out_the_lookahead(traj):
    ex = _example()
    arm = FakeArm(traj.position[0] + 0.05)
    asked = []
    sent = ex.stream_to_arm(traj, arm, arm, 0.5, confirm=lambda q: asked.append(q) or "y",
                            log=lambda m: None)  # fmt: skip
    names = arm.names()
    assert sent == len(traj.time) and asked
    assert arm.calls[0] == ("setTcp", ([0.0, 0.0, traj.robot.tool_length, 0.0, 0.0, 0.0],))
    assert arm.calls[1][0] == "setPayload" and arm.calls[1][1][0] == TOOL_MASS
    assert names.index("moveJ") < names.index("servoJ")
    servo = [args for name, args in arm.calls if name == "servoJ"]
    dt = traj.sample_period / 0.5  # the reduced speed: each sample held twice as long
    assert all(args[3] == pytest.approx(dt) for args in servo)
    held = len(servo) - len(traj.time)
    assert held * dt >= ex.LOOKAHEAD_TIME  # the last sample held for the look-ahead
    assert np.allclose(servo[-1][0], traj.position[-1])
    assert names[-2:] == ["servoStop", "stopScript"]


def test_a_far_start_is_refused_and_an_unconfirmed_one_moves_nothing(traj):
    ex = _example()
    far = FakeArm(traj.position[0] + [0.0, 0.0, 0.0, 0.0, 0.0, 2 * np.pi])
    with pytest.raises(RuntimeError, match="full turn"):
        ex.stream_to_arm(traj, far, far, confirm=lambda q: "y", log=lambda m: None)
    near = FakeArm(traj.position[0] + 0.05)
    with pytest.raises(RuntimeError, match="not confirmed"):
        ex.stream_to_arm(traj, near, near, confirm=lambda q: "", log=lambda m: None)
    assert "moveJ" not in far.names() + near.names()


def test_a_protective_stop_ends_the_stream_with_servo_stop(traj):
    ex = _example()
    arm = FakeArm(traj.position[0], stop_after=60)
    with pytest.raises(ex.StoppedError, match="protective"):
        ex.stream_to_arm(traj, arm, arm, confirm=lambda q: "y", log=lambda m: None)
    names = arm.names()
    assert names.count("servoJ") <= 60 + ex.CHECK_EVERY
    assert names[-2:] == ["servoStop", "stopScript"]
