"""The compact replay buffer: quantisation error, exact masks, reserved demonstrations, size."""

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.observations import action_space, observation_space
from sandshape.rl.buffer import QUANT, CompactReplayBuffer, dequantise, quantise


def make_buffer(size: int, n_envs: int = 2) -> CompactReplayBuffer:
    return CompactReplayBuffer(
        size, observation_space(EnvConfig()), action_space(), "cpu", n_envs=n_envs
    )


def obs_batch(rng, n_envs: int = 2) -> dict[str, np.ndarray]:
    space = observation_space(EnvConfig())
    obs = {
        k: rng.uniform(-1, 1, size=(n_envs, *v.shape)).astype(np.float32) for k, v in space.items()
    }
    for key in ("ee_mask", "goal_mask"):
        obs[key] = (obs[key] > 0).astype(np.float32)
    return obs


def test_round_trip_keeps_masks_exact_and_height_difference_within_half_a_step(rng):
    obs = obs_batch(rng)
    back = dequantise(quantise(obs))
    for key in ("ee_mask", "goal_mask", "ee_pos", "ee_pos_prev"):
        np.testing.assert_array_equal(back[key], obs[key])
    err = np.abs(back["height_diff"] - obs["height_diff"]).max()
    assert err <= 0.5 / QUANT + 1e-7
    assert back["height_diff"].dtype == np.float32


def test_a_transition_costs_under_7_kb():
    buffer = make_buffer(1000, n_envs=1)
    assert buffer.nbytes / 1000 < 7000
    assert buffer.observations["height_diff"].dtype == np.int8
    assert buffer.observations["goal_mask"].dtype == np.uint8


def test_reserved_demonstrations_survive_the_ring_wrapping(rng):
    buffer = make_buffer(20)  # 10 rows of 2 envs
    infos = [{}, {}]
    for _ in range(3):
        demo = obs_batch(rng)
        demo["ee_pos"][:] = 0.5  # marks a demonstration row
        buffer.add_demonstration(
            demo, demo, np.full((2, 3), 0.5), np.ones((2, 3)), np.zeros(2), np.zeros(2), infos
        )
    buffer.reserve_demonstrations()
    assert buffer.demo_rows == 3
    for _ in range(25):
        obs = obs_batch(rng)
        obs["ee_pos"][:] = -0.5
        buffer.add(obs, obs, np.zeros((2, 3)), np.zeros(2), np.zeros(2), infos)
    np.testing.assert_array_equal(buffer.observations["ee_pos"][:3], 0.5)
    np.testing.assert_array_equal(buffer.actions[:3], 0.5)  # executed, for the critic
    assert (buffer.observations["ee_pos"][3:] == -0.5).all()
    demo_obs, demo_actions = buffer.sample_demonstrations(16, rng)
    np.testing.assert_array_equal(demo_actions, 1.0)  # the demonstrator's labels, for cloning
    np.testing.assert_array_equal(demo_obs["ee_pos"], 0.5)
    samples = buffer.sample(8)
    assert samples.observations["height_diff"].dtype.is_floating_point
