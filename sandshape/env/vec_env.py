"""A natively batched Stable-Baselines3 VecEnv: B environments, one simulator call per step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn

from sandshape.env.config import EnvConfig
from sandshape.env.core import HeightSource, ShapingCore
from sandshape.env.episodes import check_placeable, placed_goal, sample_episode
from sandshape.env.observations import action_space, observation_space
from sandshape.env.sand_env import load_default_goals, split_info
from sandshape.goals import GoalSet


class SandShapingVecEnv(VecEnv):
    """B :class:`~sandshape.env.SandShapingEnv` in one.

    Environment ``i`` seeded with ``s`` draws exactly the episodes of a single environment
    reset with ``seed=s``, so its transitions equal those of B single environments.

    Parameters
    ----------
    num_envs : int
        Number of environments B.
    config : EnvConfig, optional
        Settings shared by all environments.
    goals : GoalSet, optional
        Goals to draw from; default the shipped set of ``split``.
    split : str
        "train" or "test" when ``goals`` is not given.
    height_source : callable, optional
        Observed heights from the simulator.
    """

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        goals: GoalSet | None = None,
        split: str = "train",
        height_source: HeightSource | None = None,
    ) -> None:
        self.config = config or EnvConfig()
        self.goals = goals if goals is not None else load_default_goals(split)
        check_placeable(self.goals, self.config)
        self.core = ShapingCore(self.config, num_envs, height_source)
        self.render_mode = None
        super().__init__(num_envs, observation_space(self.config), action_space())
        self._rngs = [seeding.np_random(None)[0] for _ in range(num_envs)]
        self._actions = np.zeros((num_envs, 3))
        self._returns = np.zeros(num_envs)

    # -- the VecEnv protocol -------------------------------------------------------------------
    def reset(self) -> dict[str, np.ndarray]:
        for env, seed in enumerate(self._seeds):
            if seed is not None:
                self._rngs[env] = seeding.np_random(seed)[0]
        self._reset_seeds()
        obs = self._start(np.arange(self.num_envs))
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, 3)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, truncated, info = self.core.step(self._actions)
        self._returns += reward
        lengths = self.core.steps.copy()
        infos = [split_info(info, env) for env in range(self.num_envs)]
        for env_info, is_truncated in zip(infos, truncated, strict=True):
            env_info["TimeLimit.truncated"] = bool(is_truncated)
        done = np.flatnonzero(truncated)
        if done.size:
            for env in done:
                infos[env]["terminal_observation"] = {k: v[env] for k, v in obs.items()}
                infos[env]["episode"] = {"r": float(self._returns[env]), "l": int(lengths[env])}
            self._returns[done] = 0.0
            obs = self._start(done)
        return obs, reward.astype(np.float32), truncated.copy(), infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        return [
            getattr(self, method_name)(*method_args, **method_kwargs)
            for _ in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    # -- helpers -------------------------------------------------------------------------------
    def _start(self, index: np.ndarray) -> dict[str, np.ndarray]:
        specs = [sample_episode(self._rngs[env], len(self.goals), self.config) for env in index]
        goals = np.stack([placed_goal(self.goals, spec, self.config) for spec in specs])
        starts = np.stack([spec.ee_start for spec in specs])
        return self.core.reset(goals, starts, index)
