"""Planner demonstrations (B-CPP or MPC) in the training environment, written straight into a
replay buffer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.env.core import ShapingCore
from sandshape.env.episodes import placed_goal, sample_episode
from sandshape.errors import ConfigError
from sandshape.goals import GoalSet, goal_mask
from sandshape.options import config_from_options
from sandshape.planners.base import EpisodeBatch, Strategy
from sandshape.planners.bcpp import BcppConfig, BcppStrategy
from sandshape.registry import Registry

LIFT = np.array([0.0, 0.0, 1.0])
"""The demonstrator's action once its plan is done: straight up, out of the sand."""


DEMONSTRATORS = Registry(
    "demonstrator",
    {
        "bcpp": "sandshape.planners.bcpp:BcppStrategy",
        "mpc": "sandshape.planners.mpc:MpcStrategy",
    },
)
"""Planners that can demonstrate, by name (the same names as ``--method``)."""


def make_demonstrator(spec: str, planner_config: BcppConfig | None = None) -> Strategy:
    """The demonstrator of ``spec``: ``name`` or ``name:key=value,...`` (e.g. ``mpc:preset=fast``).

    ``planner_config`` is B-CPP's configuration when ``spec`` is a plain ``bcpp``.

    Raises
    ------
    ConfigError
        For an unknown planner, an unknown option or a bad option value.
    """
    name, _, rest = spec.strip().partition(":")
    options = []
    for item in filter(None, (part.strip() for part in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"demonstrator option {item!r} in {spec!r} is not key=value")
        options.append((key.strip().lower(), value.strip()))
    cls = DEMONSTRATORS.load(name)
    if cls is BcppStrategy and not options and planner_config is not None:
        return BcppStrategy(planner_config)
    return cls(config_from_options(cls.config_class, options, f"demonstrator {name!r}"))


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
    demonstrator: str = "bcpp",
    progress=None,
) -> DemoStats:
    """Run a planner for whole 40-step episodes of the training environment into ``buffer``.

    Episodes are drawn like the VecEnv draws them (goal, shift, start in the start cuboid).
    ``demonstrator`` names the planner (:func:`make_demonstrator`; ``planner_config`` sets
    plain ``bcpp``). B-CPP follows its plan and then lifts the tool for the rest of the
    horizon; MPC plans every step on the true state of the demonstration boxes (it is bound
    to their simulator) and holds the tool out of the sand once it has stopped. Either way
    the demonstrations show an episode's end too. In a share ``noisy_share`` of the episodes the
    executed action carries Gaussian noise of std ``noise`` while the stored label stays the
    planner's own (corrective) action, so that cloning sees states off the planner's path
    (DART, Laskey et al. 2017). ``buffer`` advances one row of ``n_envs``
    transitions per step, as it does in training; ``episodes`` rounds up to whole rows.
    ``progress``, if given, is called with the episodes done after each row.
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
        planner = make_demonstrator(demonstrator, planner_config)
        # planners that plan on the true sand (MPC) read the demonstration boxes themselves
        planner.bind_sim(core.sim.get_state)
        planner.bind_observed(core.observed)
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
        if progress is not None:
            progress(len(returns) * n_envs)
    return DemoStats(
        rounds * n_envs, rounds * n_envs * env_config.max_steps, float(np.mean(returns))
    )
