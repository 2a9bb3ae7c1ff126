"""A Gymnasium-native vector env over the batched core, for CleanRL-style training loops.

``gymnasium.make_vec("sandshape/SandShaping-v0", num_envs=B)`` builds it (its
``vector_entry_point``); one simulator call advances all B boxes.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from sandshape.env.batch import BatchedEnv
from sandshape.errors import ConfigError


class SandShapingVectorEnv(BatchedEnv, VectorEnv):
    """B :class:`~sandshape.env.SandShapingEnv` as one ``gymnasium.vector.VectorEnv``.

    Episodes restart in the same step that ends them (``AutoresetMode.SAME_STEP``): the
    ending observation and info are in ``infos["final_obs"]`` and ``infos["final_info"]``.
    ``reset(seed=s)`` seeds environment ``i`` with ``s + i``, as ``SyncVectorEnv`` does, so
    the transitions equal those of a ``SyncVectorEnv`` of single environments.

    Parameters
    ----------
    num_envs : int
        Number of environments B.
    config, goals, split, height_source, embodiment, render_mode
        As for :class:`~sandshape.env.SandShapingEnv`.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 4,
        "autoreset_mode": AutoresetMode.SAME_STEP,
    }

    def _init_spaces(self, num_envs: int, single_observation_space, single_action_space) -> None:
        self.num_envs = num_envs
        self.single_observation_space = single_observation_space
        self.single_action_space = single_action_space
        self.observation_space = batch_space(single_observation_space, num_envs)
        self.action_space = batch_space(single_action_space, num_envs)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if isinstance(seed, int | np.integer):
            seeds: list[int | None] = [int(seed) + env for env in range(self.num_envs)]
        else:
            seeds = list(seed) if seed is not None else [None] * self.num_envs
        if len(seeds) != self.num_envs:
            raise ConfigError(f"reset needs {self.num_envs} seeds, got {len(seeds)}")
        for env, env_seed in enumerate(seeds):
            self.batch.seed(env, env_seed)
        index = np.arange(self.num_envs)
        obs, reset_infos = self.batch.start(index, [options] * self.num_envs)
        return obs, _stack_infos(reset_infos)

    def step(self, actions: np.ndarray):
        obs, reward, truncated, info = self.batch.core.step(actions)
        # The layout of SyncVectorEnv in SAME_STEP mode: a restarted environment's entries are
        # its reset info, its step info moves to "final_info" (masks "_key" say whose is whose).
        running = ~truncated
        infos: dict[str, Any] = {}
        for key, value in info.items() if running.any() else ():
            infos[key], infos[f"_{key}"] = value, running.copy()
        done = np.flatnonzero(truncated)
        if done.size:
            for env in done:
                final_info = {key: value[env] for key, value in info.items()}
                final_obs = {key: value[env] for key, value in obs.items()}
                infos = self._add_info(
                    infos, {"final_obs": final_obs, "final_info": final_info}, env
                )
            obs, restarted = self.batch.start(done)
            for env, reset_info in zip(done, restarted, strict=True):
                infos = self._add_info(infos, reset_info, env)
        terminated = np.zeros(self.num_envs, dtype=bool)
        return obs, reward.astype(np.float64), terminated, truncated.copy(), infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each environment's ``rgb_array`` rendering (None without a render mode)."""
        images = self._images()
        return tuple(images) if images is not None else None


def _stack_infos(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """Per-env reset infos in the vector layout: ``key -> (B,)`` values and ``_key`` masks."""
    stacked: dict[str, Any] = {}
    for key in infos[0]:
        values = [info[key] for info in infos]
        stacked[key] = np.array(values) if key != "shift" else np.array(values, dtype=np.int64)
        stacked[f"_{key}"] = np.ones(len(infos), dtype=bool)
    return stacked
