import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from sandshape.env import SandShapingEnv, SandShapingVecEnv


def test_batched_equals_single_envs(small_goals):
    """Same seeds, same actions: the VecEnv and B single envs give identical transitions."""
    n, seed, steps = 4, 21, 45  # past one horizon, so the auto-reset is covered too
    vec = SandShapingVecEnv(n, goals=small_goals)
    vec.seed(seed)
    reference = DummyVecEnv([lambda: SandShapingEnv(goals=small_goals) for _ in range(n)])
    reference.seed(seed)
    obs_v, obs_r = vec.reset(), reference.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, n, 3)).astype(np.float32)
    for t in range(steps):
        for key in obs_v:
            np.testing.assert_array_equal(obs_v[key], obs_r[key], err_msg=f"{key} at {t}")
        obs_v, rew_v, done_v, info_v = vec.step(actions[t])
        obs_r, rew_r, done_r, info_r = reference.step(actions[t])
        np.testing.assert_array_equal(rew_v, rew_r)
        np.testing.assert_array_equal(done_v, done_r)
        for a, b in zip(info_v, info_r, strict=True):
            assert a.get("TimeLimit.truncated") == b.get("TimeLimit.truncated")
            assert a["d_hat_mm"] == b["d_hat_mm"]
            if "terminal_observation" in b:
                for key in b["terminal_observation"]:
                    np.testing.assert_array_equal(
                        a["terminal_observation"][key], b["terminal_observation"][key]
                    )
    assert not done_v.any()


def test_vec_env_resets_all_at_the_horizon(small_goals):
    """Episode statistics come from VecMonitor, complete (r, l, t), as for any VecEnv."""
    vec = VecMonitor(SandShapingVecEnv(3, goals=small_goals))
    vec.seed(0)
    vec.reset()
    total = np.zeros(3)
    for _ in range(40):
        _, rewards, dones, infos = vec.step(np.zeros((3, 3), dtype=np.float32))
        total += rewards
    assert dones.all()
    assert all(info["TimeLimit.truncated"] and info["episode"]["l"] == 40 for info in infos)
    np.testing.assert_allclose([info["episode"]["r"] for info in infos], total, rtol=1e-5)
    assert all(info["episode"]["t"] >= 0 for info in infos)
