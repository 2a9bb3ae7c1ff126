"""Residual RL on top of a planner: the learner's action is a correction to the planner's.

:class:`ResidualVecEnv` makes the correction the action of the MDP the learner sees: each
step it asks the base planner (B-CPP by default) for its action in every box, adds the
learner's correction times ``scale`` and steps the boxes with the clipped sum
(:func:`~sandshape.policy.residual.compose`, the same function the NumPy strategy acts with).
:func:`zero_correction` zero-initialises the actor's last layer, so that before any update the
policy *is* the planner (step 0 scores exactly as B-CPP), and :func:`collect_base_rollouts`
fills the replay buffer's demonstration part with the planner's own episodes in this MDP (a
correction of zero, labelled zero) for the critic to warm up on before the actor moves.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnvWrapper

from sandshape.episodes.strategy import EpisodeBatch
from sandshape.errors import ConfigError
from sandshape.policy.residual import BaseActions, ResidualSpec, compose


class ResidualVecEnv(VecEnvWrapper):
    """A VecEnv whose actions are corrections of a base planner's actions.

    Parameters
    ----------
    venv : VecEnv
        The (possibly wrapped) :class:`~sandshape.env.SandShapingVecEnv`; its innermost env's
        core gives the base planner each episode's goal and start.
    spec : ResidualSpec
        The base planner and the correction's scale.
    seed : int
        Seed of the base planner's per-episode generators (B-CPP draws nothing; a planner
        that does draws reproducibly).
    """

    def __init__(self, venv, spec: ResidualSpec, seed: int = 0) -> None:
        super().__init__(venv)
        self.spec = spec
        self.base = BaseActions(spec)
        self._core = venv.unwrapped.core
        self._seed = seed
        self._episodes = 0
        self._obs: dict[str, np.ndarray] | None = None

    def _plan(self, obs: dict[str, np.ndarray]) -> None:
        """The base planner plans the episodes that start with ``obs`` (all boxes at once:
        every episode lasts ``max_steps``, so the boxes restart together)."""
        core = self._core
        n = self.num_envs
        rngs = tuple(np.random.default_rng([self._seed, self._episodes + k]) for k in range(n))
        self._episodes += n
        batch = EpisodeBatch(
            core.goal.copy(), core.goal_mask.copy(), core.ee_pos.copy(), core.config, rngs
        )
        self.base.reset(batch, obs)
        self._obs = obs

    def reset(self):
        obs = self.venv.reset()
        self._plan(obs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        assert self._obs is not None, "reset() first"
        base = self.base.act(self._obs)
        self.venv.step_async(compose(base, actions, self.spec.scale).astype(np.float32))

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        if done.any():
            if not done.all():
                raise ConfigError(
                    "a residual needs boxes that restart together (episodes of one length)"
                )
            self._plan(obs)
        else:
            self._obs = obs
        return obs, reward, done, infos


def last_linear(module: torch.nn.Module) -> torch.nn.Linear:
    """The last ``nn.Linear`` of ``module`` (TD3's ``mu`` is a Sequential ending in tanh)."""
    linears = [m for m in module.modules() if isinstance(m, torch.nn.Linear)]
    if not linears:
        raise TypeError(f"{type(module).__name__} has no linear layer")
    return linears[-1]


def zero_correction(model, initial_std: float) -> None:
    """Zero the actor's action layer, so that its deterministic correction is exactly 0 (the
    policy is its base planner), and for a squashed-Gaussian actor (TQC, SAC) start the
    state-independent exploration std at ``initial_std`` instead of about 1, which would
    drown the planner in noise before the critic knows anything."""
    actor = model.actor
    with torch.no_grad():
        layer = last_linear(actor.mu)
        layer.weight.zero_()
        layer.bias.zero_()
        if hasattr(actor, "log_std") and isinstance(actor.log_std, torch.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(float(np.log(initial_std)))
    if hasattr(model, "actor_target"):
        model.actor_target.load_state_dict(actor.state_dict())


def collect_base_rollouts(
    model, episodes: int, rng: np.random.Generator, noise: float = 0.0, noisy_share: float = 0.5
) -> int:
    """The base planner's own episodes into the demonstration part of ``model``'s replay
    buffer, labelled with the zero correction; returns the transitions.

    In a share ``noisy_share`` of the episodes the executed correction is Gaussian noise of
    std ``noise`` (clipped to [-1, 1]) instead of zero: a critic that only ever saw the zero
    correction knows nothing of how the value changes with it, and an actor following that
    critic's extrapolated gradient left the sand within 32 updates in our first run. The label
    stays zero (the planner's own action), so the cloning regulariser pulls towards it.

    ``model.env`` must be a :class:`ResidualVecEnv` (possibly inside other wrappers); its
    rewards are those the learner sees (scaled). ``episodes`` rounds up to whole rows of
    ``n_envs`` boxes. The env is reset afterwards by ``model.learn``.
    """
    env = model.env
    buffer = model.replay_buffer
    n = env.num_envs
    length = env.unwrapped.config.max_steps
    rounds = -(-episodes // n)
    zeros = np.zeros((n, 3), dtype=np.float32)
    obs = env.reset()
    for step in range(rounds * length):
        if step % length == 0:  # the boxes restart together: one noise level per episode
            sigma = np.where(rng.uniform(size=n) < noisy_share, noise, 0.0)[:, None]
        executed = np.clip(sigma * rng.standard_normal((n, 3)), -1.0, 1.0).astype(np.float32)
        env.step_async(executed)
        next_obs, reward, done, infos = env.step_wait()
        stored = {k: v.copy() for k, v in next_obs.items()}
        for i in np.flatnonzero(done):  # the episode's own last observation, not the next's
            for key, value in infos[i]["terminal_observation"].items():
                stored[key][i] = value
        buffer.add_demonstration(obs, stored, executed, zeros, reward, done, infos)
        obs = next_obs
    model._last_obs = None  # learn() starts from a fresh reset
    return rounds * n * length
