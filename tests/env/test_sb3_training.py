"""The batched VecEnv plugs into Stable-Baselines3 training as it is."""

import pytest
from sb3_contrib import TQC

from sandshape.env import SandShapingVecEnv


@pytest.mark.slow
def test_tqc_trains_a_few_hundred_steps_on_the_vec_env(small_goals):
    vec = SandShapingVecEnv(4, goals=small_goals)
    vec.seed(0)
    model = TQC(
        "MultiInputPolicy",
        vec,
        learning_starts=50,
        buffer_size=2000,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32], "n_critics": 2, "n_quantiles": 25},
        top_quantiles_to_drop_per_net=2,
        seed=0,
    )
    model.learn(200)
    assert model.num_timesteps == 200
    assert model.replay_buffer.size() * vec.num_envs >= 200
