"""A natively batched Stable-Baselines3 VecEnv: B environments, one simulator call per step.

This module imports Stable-Baselines3 (and with it torch); ``sandshape.env`` loads it only when
``SandShapingVecEnv`` is first used.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from sandshape.env.batch import BatchedEnv
from sandshape.env.sand_env import split_info


class SandShapingVecEnv(BatchedEnv, VecEnv):
    """B :class:`~sandshape.env.SandShapingEnv` in one, for Stable-Baselines3.

    Environment ``i`` seeded with ``s`` draws exactly the episodes of a single environment
    reset with ``seed=s``, so its transitions equal those of B single environments in a
    ``DummyVecEnv``. Episode statistics are left to ``VecMonitor``; ``reset_infos`` holds each
    environment's ``goal_index`` and ``shift``; ``set_options`` passes reset options
    (``{"episode": EpisodeSpec}``) to the next reset.

    ``get_attr``/``set_attr`` keep attributes per environment: a value set for some
    environments is what ``get_attr`` returns for them, the VecEnv's own attribute for the
    rest (the dynamics are shared, so only attributes set on all environments change them).
    ``env_method`` calls ``render`` and ``reset`` per environment, any other method once per
    index on the VecEnv. Spaces, rewards and episodes are those of ``SandShapingEnv``.

    Parameters
    ----------
    num_envs : int
        Number of environments B.
    config, goals, split, height_source, embodiment
        As for :class:`~sandshape.env.SandShapingEnv` (one ``config`` for all B).
    render_mode : str, optional
        ``"rgb_array"``: ``get_images()`` returns each box's rendering, ``render()`` tiles them
        (``VecVideoRecorder`` works).
    """

    def _init_spaces(self, num_envs: int, single_observation_space, single_action_space) -> None:
        self.core = self.batch.core
        # Set before VecEnv.__init__, which reads render_mode through get_attr.
        self._env_attrs: list[dict[str, Any]] = [{} for _ in range(num_envs)]
        self._env_ids = range(num_envs)
        VecEnv.__init__(self, num_envs, single_observation_space, single_action_space)
        self._actions = np.zeros((num_envs, 3))

    # -- the VecEnv protocol -------------------------------------------------------------------
    def reset(self):
        for env, seed in enumerate(self._seeds):
            self.batch.seed(env, seed)
        obs, self.reset_infos = self.batch.start(np.arange(self.num_envs), self._options)
        # Seeds and options are used once, as in DummyVecEnv.
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.core.check_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, truncated, info = self.core.step(self._actions)
        infos = [split_info(info, env) for env in range(self.num_envs)]
        for env_info, is_truncated in zip(infos, truncated, strict=True):
            env_info["TimeLimit.truncated"] = bool(is_truncated)
        done = np.flatnonzero(truncated)
        if done.size:
            for env in done:
                infos[env]["terminal_observation"] = {k: v[env] for k, v in obs.items()}
            obs, restarted = self.batch.start(done)
            for env, reset_info in zip(done, restarted, strict=True):
                self.reset_infos[env] = reset_info
        return obs, reward.astype(np.float32), truncated.copy(), infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        values = []
        for env in self._get_indices(indices):
            own = self._env_attrs[env]
            values.append(own[attr_name] if attr_name in own else getattr(self, attr_name))
        return values

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        chosen = list(self._get_indices(indices))
        if sorted(chosen) == list(self._env_ids):
            setattr(self, attr_name, value)
            for own in self._env_attrs:
                own.pop(attr_name, None)
            return
        for env in chosen:
            self._env_attrs[env][attr_name] = value

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        per_env = {"render": self._render_one, "reset": self._reset_one}
        results = []
        for env in self._get_indices(indices):
            if method_name in per_env:
                results.append(per_env[method_name](env, *method_args, **method_kwargs))
            else:
                results.append(getattr(self, method_name)(*method_args, **method_kwargs))
        return results

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        images = self._images()
        return images if images is not None else [None for _ in range(self.num_envs)]

    # -- per-environment methods ---------------------------------------------------------------
    def _render_one(self, env: int) -> np.ndarray | None:
        return self.batch.image(env) if self.render_mode == "rgb_array" else None

    def _reset_one(
        self, env: int, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Restart environment ``env`` only, as ``SandShapingEnv.reset`` does."""
        self.batch.seed(env, seed)
        obs, infos = self.batch.start(np.array([env]), [options])
        self.reset_infos[env] = infos[0]
        return {key: value[env] for key, value in obs.items()}, infos[0]
