"""Planner demonstrations (B-CPP or MPC) in the training environment, written straight into a
replay buffer through the rollout's ``on_step`` hook."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes.draw import sampled_batch
from sandshape.episodes.methods import MethodSpec, make_strategy
from sandshape.episodes.run import Step, rollout
from sandshape.episodes.strategy import LIFT, Strategy
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet


def make_demonstrator(spec: str | MethodSpec) -> Strategy:
    """The demonstrator of method ``spec`` (e.g. ``bcpp:tool_depth=lowest``, ``mpc:preset=fast``).

    Raises
    ------
    ConfigError
        For an unknown method, one that cannot demonstrate (its class does not set
        ``demonstrates``), an unknown option or a bad option value.
    """
    strategy = make_strategy(spec)
    if not strategy.demonstrates:
        raise ConfigError(
            f"method {strategy.name!r} cannot demonstrate; use a planner such as bcpp or mpc"
        )
    return strategy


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
    noise: float = 0.0,
    noisy_share: float = 0.5,
    demonstrator: str = "bcpp",
    progress=None,
) -> DemoStats:
    """Run a planner for whole 40-step episodes of the training environment into ``buffer``.

    Episodes are drawn like the VecEnv draws them (goal, shift, start in the start cuboid).
    ``demonstrator`` names the planner (:func:`make_demonstrator`). B-CPP follows its plan and
    then lifts the tool for the rest of the horizon; MPC plans every step on the true state of
    the demonstration boxes (it is bound to their simulator) and holds the tool out of the sand
    once it has stopped. Either way the demonstrations show an episode's end too. In a share
    ``noisy_share`` of the episodes the executed action carries Gaussian noise of std ``noise``
    while the stored label stays the planner's own (corrective) action, so that cloning sees
    states off the planner's path (DART, Laskey et al. 2017). ``buffer`` advances one row of
    ``n_envs`` transitions per step, as it does in training; ``episodes`` rounds up to whole
    rows. ``progress``, if given, is called with the episodes done after each row.
    """
    n_envs = buffer.n_envs
    rounds = -(-episodes // n_envs)
    returns = []
    for _ in range(rounds):
        planner = make_demonstrator(demonstrator)
        returns.append(
            _demonstrate(planner, buffer, goals, env_config, rng, reward_scale, noise, noisy_share)
        )
        if progress is not None:
            progress(len(returns) * n_envs)
    transitions = rounds * n_envs * env_config.max_steps
    return DemoStats(rounds * n_envs, transitions, float(np.mean(returns)))


def _demonstrate(
    planner: Strategy,
    buffer,
    goals: GoalSet,
    env_config: EnvConfig,
    rng: np.random.Generator,
    reward_scale: float,
    noise: float,
    noisy_share: float,
) -> np.ndarray:
    """One row of ``buffer.n_envs`` demonstration episodes into ``buffer``; their returns."""
    n_envs, length = buffer.n_envs, env_config.max_steps
    batch = sampled_batch(rng, goals, n_envs, env_config)
    sigma = np.where(rng.uniform(size=n_envs) < noisy_share, noise, 0.0)[:, None]
    total = np.zeros(n_envs)

    def explore(t: int, labels: np.ndarray) -> np.ndarray:
        return np.clip(labels + sigma * rng.standard_normal((n_envs, 3)), -1.0, 1.0)

    def record(step: Step) -> None:
        reward = step.reward * reward_scale
        total[:] += reward
        truncated = np.full(n_envs, step.t + 1 >= length)
        buffer.add_demonstration(
            step.obs,
            step.next_obs,
            step.executed.astype(np.float32),
            step.actions.astype(np.float32),
            reward,
            truncated,
            [{"TimeLimit.truncated": bool(done)} for done in truncated],
        )

    rollout(planner, batch, length=length, idle_action=LIFT, explore=explore, on_step=record)
    return total
