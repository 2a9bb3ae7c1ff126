"""The batched VecEnv behaves like a DummyVecEnv of single envs, and the Gymnasium vector env
like a SyncVectorEnv, on everything the two ecosystems use."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import DummyVecEnv

from sandshape.env import EpisodeSpec, SandShapingEnv, SandShapingVecEnv, SandShapingVectorEnv
from sandshape.errors import ConfigError


def _pair(goals, n=3, render_mode=None):
    vec = SandShapingVecEnv(n, goals=goals, render_mode=render_mode)
    ref = DummyVecEnv(
        [lambda: SandShapingEnv(goals=goals, render_mode=render_mode) for _ in range(n)]
    )
    return vec, ref


def _assert_obs_equal(a, b):
    for key in b:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_reset_infos_and_set_options_match_dummy_vec_env(small_goals):
    vec, ref = _pair(small_goals)
    spec = EpisodeSpec(goal_index=2, shift=(1, -1), ee_start=np.array([0.1, 0.2, 0.09]))
    for env in (vec, ref):
        env.seed(5)
        env.set_options([{"episode": spec}, {}, {}])
    _assert_obs_equal(vec.reset(), ref.reset())
    assert vec.reset_infos == ref.reset_infos
    assert vec.reset_infos[0] == {"goal_index": 2, "shift": (1, -1)}
    # options are used once: the next reset draws again, like DummyVecEnv's
    _assert_obs_equal(vec.reset(), ref.reset())
    assert vec.reset_infos == ref.reset_infos
    assert vec.reset_infos[0]["goal_index"] != 2 or vec.reset_infos[0]["shift"] != (1, -1)
    # auto-reset at the horizon refreshes reset_infos as DummyVecEnv does
    for _ in range(40):
        vec.step(np.zeros((3, 3), dtype=np.float32))
        ref.step(np.zeros((3, 3), dtype=np.float32))
    assert vec.reset_infos == ref.reset_infos


def test_attributes_and_methods_per_env(small_goals):
    vec, ref = _pair(small_goals, render_mode="rgb_array")
    for env in (vec, ref):
        env.seed(1)
        env.reset()
    assert vec.get_attr("render_mode") == ref.get_attr("render_mode") == ["rgb_array"] * 3
    for env in (vec, ref):
        env.set_attr("difficulty", 7, indices=[1])
        assert env.get_attr("difficulty", indices=[1]) == [7]
        with pytest.raises(AttributeError):
            env.get_attr("difficulty", indices=[0])
        env.set_attr("difficulty", 2)
        assert env.get_attr("difficulty") == [2, 2, 2]
    for got, expected in zip(
        vec.env_method("render", indices=[0, 2]),
        ref.env_method("render", indices=[0, 2]),
        strict=True,
    ):
        np.testing.assert_array_equal(got, expected)
    (obs_v, info_v), (obs_r, info_r) = (
        env.env_method("reset", indices=[1], seed=11)[0] for env in (vec, ref)
    )
    assert info_v == info_r
    _assert_obs_equal(obs_v, obs_r)
    assert vec.env_is_wrapped(gym.Wrapper) == [False] * 3


def test_images_for_video_recording(small_goals):
    vec, ref = _pair(small_goals, render_mode="rgb_array")
    for env in (vec, ref):
        env.seed(3)
        env.reset()
        env.step(np.full((3, 3), 0.5, dtype=np.float32))
    images_v, images_r = vec.get_images(), ref.get_images()
    assert len(images_v) == 3 and images_v[0].ndim == 3 and images_v[0].dtype == np.uint8
    for a, b in zip(images_v, images_r, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(vec.render(), ref.render())  # tiled, as VecVideoRecorder reads
    assert SandShapingVecEnv(2, goals=small_goals).get_images() == [None, None]


@pytest.mark.parametrize(
    "actions", [np.zeros((3,)), np.zeros((2, 3)), np.zeros((3, 3, 1)), np.full((3, 3), np.nan)]
)
def test_vec_env_refuses_bad_actions_before_any_change(small_goals, actions):
    vec = SandShapingVecEnv(3, goals=small_goals)
    vec.seed(0)
    obs = vec.reset()
    with pytest.raises(ConfigError):
        vec.step(actions)
    np.testing.assert_array_equal(vec.core.steps, 0)
    _assert_obs_equal(vec.core.observe(), obs)
    vec.step(np.zeros((3, 3)))


def test_gymnasium_vector_env_matches_sync_vector_env(small_goals):
    n, steps = 3, 42
    vec = SandShapingVectorEnv(n, goals=small_goals)
    ref = gym.vector.SyncVectorEnv(
        [lambda: SandShapingEnv(goals=small_goals) for _ in range(n)],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )
    assert vec.single_observation_space == ref.single_observation_space
    assert vec.action_space == ref.action_space
    obs_v, info_v = vec.reset(seed=8)
    obs_r, info_r = ref.reset(seed=8)
    _assert_obs_equal(obs_v, obs_r)
    np.testing.assert_array_equal(info_v["goal_index"], info_r["goal_index"])
    actions = np.random.default_rng(1).uniform(-1, 1, size=(steps, n, 3)).astype(np.float32)
    for t in range(steps):
        obs_v, rew_v, term_v, trunc_v, info_v = vec.step(actions[t])
        obs_r, rew_r, term_r, trunc_r, info_r = ref.step(actions[t])
        _assert_obs_equal(obs_v, obs_r)
        np.testing.assert_array_equal(rew_v, rew_r)
        np.testing.assert_array_equal(term_v, term_r)
        np.testing.assert_array_equal(trunc_v, trunc_r)
        assert sorted(info_v) == sorted(info_r)
        for key in info_r:
            if key not in ("final_obs", "final_info"):
                np.testing.assert_array_equal(info_v[key], info_r[key], err_msg=key)
        if trunc_r.any():
            assert t == 39
            for a, b in zip(info_v["final_obs"], info_r["final_obs"], strict=True):
                _assert_obs_equal(a, b)
            final_v, final_r = info_v["final_info"], info_r["final_info"]
            assert sorted(final_v) == sorted(final_r)
            for key in final_r:
                np.testing.assert_array_equal(final_v[key], final_r[key], err_msg=key)
