"""B-CPP demonstrations in the training environment, written straight into a replay buffer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.episodes import placed_goal, sample_episode
from sandshape.goals import GoalSet, goal_mask
from sandshape.planners.base import EpisodeBatch
from sandshape.planners.bcpp import BcppConfig, BcppStrategy

LIFT = np.array([0.0, 0.0, 1.0])
"""The demonstrator's action once its plan is done: straight up, out of the sand."""


@dataclass(frozen=True)
class DemoStats:
    """What the demonstrations contain."""

    episodes: int
    transitions: int
    mean_return: float
    """Mean undiscounted return of an episode, as the learner sees it (scaled)."""


def collect_demonstrations(
    buffer,
    goals: GoalSet,
    env_config: EnvConfig,
    episodes: int,
    rng: np.random.Generator,
    reward_scale: float = 1.0,
    planner_config: BcppConfig | None = None,
    noise: float = 0.0,
    noisy_share: float = 0.5,
) -> DemoStats:
    """Run B-CPP for whole 40-step episodes of the training environment into ``buffer``.

    Episodes are drawn like the VecEnv draws them (goal, shift, start in the start cuboid).
    B-CPP follows its plan and then lifts the tool for the rest of the horizon, so that the
    demonstrations show an episode's end too. In a share ``noisy_share`` of the episodes the
    executed action carries Gaussian noise of std ``noise`` while the stored label stays the
    planner's own (corrective) action, so that cloning sees states off the planner's path
    (DART, Laskey et al. 2017). ``buffer`` advances one row of ``n_envs``
    transitions per step, as it does in training; ``episodes`` rounds up to whole rows.
    """
    n_envs = buffer.n_envs
    rounds = -(-episodes // n_envs)
    returns = []
    for _ in range(rounds):
        specs = [sample_episode(rng, len(goals), env_config) for _ in range(n_envs)]
        placed = np.stack([placed_goal(goals, spec, env_config) for spec in specs])
        starts = np.stack([spec.ee_start for spec in specs])
        core = ShapingCore(env_config, n_envs)
        obs = core.reset(placed, starts)
        rngs = tuple(np.random.default_rng(rng.integers(2**63)) for _ in range(n_envs))
        masks = goal_mask(placed, env_config.sand.h0)
        batch = EpisodeBatch(placed, masks, starts, env_config, rngs)
        planner = BcppStrategy(planner_config)
        planner.reset(batch, obs)
        total = np.zeros(n_envs)
        sigma = np.where(rng.uniform(size=n_envs) < noisy_share, noise, 0.0)[:, None]
        for t in range(env_config.max_steps):
            labels = planner.act(obs)
            labels[t >= planner.horizon] = LIFT
            executed = np.clip(labels + sigma * rng.standard_normal((n_envs, 3)), -1.0, 1.0)
            next_obs, reward, truncated, _ = core.step(executed)
            reward = reward * reward_scale
            total += reward
            infos = [{"TimeLimit.truncated": bool(done)} for done in truncated]
            buffer.add_demonstration(
                obs,
                next_obs,
                executed.astype(np.float32),
                labels.astype(np.float32),
                reward,
                truncated,
                infos,
            )
            obs = next_obs
        returns.append(total)
    return DemoStats(
        rounds * n_envs, rounds * n_envs * env_config.max_steps, float(np.mean(returns))
    )
