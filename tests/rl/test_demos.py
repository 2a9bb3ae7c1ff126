"""Demonstrations from either planner: MPC plans on the true boxes of the demonstration env."""

import numpy as np
import pytest

from sandshape.env.config import EnvConfig
from sandshape.env.observations import action_space, observation_space
from sandshape.errors import ConfigError
from sandshape.planners.bcpp import BcppStrategy
from sandshape.planners.mpc import MpcStrategy
from sandshape.rl.buffer import CompactReplayBuffer
from sandshape.rl.config import TrainConfig
from sandshape.rl.demos import collect_demonstrations, make_demonstrator

TINY_MPC = "mpc:preset=fast,samples=8,iters=1"


def demo_buffer(n_envs: int) -> CompactReplayBuffer:
    config = EnvConfig()
    return CompactReplayBuffer(
        4 * n_envs * config.max_steps,
        observation_space(config),
        action_space(),
        "cpu",
        n_envs=n_envs,
    )


def test_mpc_demonstrations_fill_the_buffer_with_corrective_labels(small_goals):
    config = EnvConfig()
    buffer = demo_buffer(2)
    # MpcStrategy refuses to reset without the simulator: this runs only if it was bound
    stats = collect_demonstrations(
        buffer,
        small_goals,
        config,
        2,
        np.random.default_rng(3),
        noise=0.3,
        noisy_share=1.0,
        demonstrator=TINY_MPC,
    )
    rows = config.max_steps
    assert stats.transitions == 2 * rows and buffer.pos == rows
    labels, executed = buffer.labels[:rows], buffer.actions[:rows]
    assert np.abs(labels).max() <= 1.0 and np.abs(executed).max() <= 1.0
    # the noise moved the executed actions off the labels, which stay the planner's own
    assert np.abs(labels - executed).mean() > 0.05
    # the planner went into the sand, then held the tool up: its last label is a pure lift
    assert (labels[:, :, 2] < 0).any()
    np.testing.assert_array_equal(labels[-1, :, :2], 0.0)
    assert (labels[-1, :, 2] >= 0).all()
    assert stats.mean_return > 0  # it shaped the sand towards the goal


def test_noise_free_demonstrations_execute_the_labels(small_goals):
    buffer = demo_buffer(2)
    collect_demonstrations(
        buffer, small_goals, EnvConfig(), 2, np.random.default_rng(4), demonstrator=TINY_MPC
    )
    np.testing.assert_array_equal(buffer.labels[:40], buffer.actions[:40])


def test_demonstrator_specs():
    assert isinstance(make_demonstrator("bcpp"), BcppStrategy)
    mpc = make_demonstrator("MPC:preset=fast, samples=8")
    assert isinstance(mpc, MpcStrategy)
    assert (mpc.config.samples, mpc.config.horizon) == (8, 3)
    assert TrainConfig(demonstrator="mpc:preset=fast").demonstrator == "mpc:preset=fast"
    for bad in ("foo", "mpc:preset=slow", "mpc:samples", "mpc:colour=red"):
        with pytest.raises(ConfigError):
            make_demonstrator(bad)
        with pytest.raises(ConfigError):
            TrainConfig(demonstrator=bad)


def test_only_planners_demonstrate_and_old_configs_keep_their_depth_rule():
    with pytest.raises(ConfigError, match="cannot demonstrate"):
        make_demonstrator("rand")
    bcpp = make_demonstrator(TrainConfig().demonstrator)
    assert bcpp.config.tool_depth.value == "lowest"
    # a training config written when the depth rule was a separate option
    old = TrainConfig().to_dict()
    old.pop("demonstrator")
    old.update(demonstrator="bcpp", demo_tool_depth="highest")
    assert TrainConfig.from_dict(old).demonstrator == "bcpp:tool_depth=highest"
