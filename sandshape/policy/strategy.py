"""The RL strategy: a trained policy file driving B episodes with one forward pass per step.

The forward pass is NumPy's (:class:`~sandshape.policy.network.NumpyActor`), so ``--method rl``
needs no torch; a policy from training (a torch module) drives it through a snapshot of its
weights (:func:`sandshape.rl.actor.snapshot`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from sandshape.env.config import EnvConfig
from sandshape.episodes.strategy import EpisodeBatch, Strategy, lift_actions
from sandshape.errors import ConfigError, PolicyFileError
from sandshape.policy.file import LoadedPolicy, load_policy, read_header
from sandshape.policy.network import sigmoid, softmax
from sandshape.policy.residual import BaseActions, compose
from sandshape.policy.shipped import DEFAULT_POLICY, policy_path, shipped_policies


@dataclass(frozen=True)
class RlConfig:
    """Options of the RL strategy.

    Parameters
    ----------
    path : str
        Policy file; empty for the shipped default policy.
    deterministic : bool
        Act with the policy's mean action (True) or sample from it, with noise drawn from each
        episode's own generator so that results stay reproducible.
    stop_threshold : float, optional
        A binned policy (the dagger recipe) stops for good once its stop probability passes
        this; other policies ignore it. None (default): the threshold the policy file records
        (``provenance.stop_threshold``, chosen on validation episodes before it was shipped),
        else :data:`DEFAULT_STOP_THRESHOLD`.
    """

    path: str = ""
    deterministic: bool = True
    stop_threshold: float | None = None

    def __post_init__(self) -> None:
        if self.stop_threshold is not None and not 0.0 <= self.stop_threshold <= 1.0:
            raise ConfigError(f"stop_threshold must lie in [0, 1], got {self.stop_threshold}")


DEFAULT_STOP_THRESHOLD = 0.5
"""Stop threshold of a binned policy whose file records none."""


def recorded_stop_threshold(header: dict) -> float:
    """The stop threshold a policy file's header records (:data:`DEFAULT_STOP_THRESHOLD` when
    none); PolicyFileError when it is not a number in [0, 1]."""
    value = header.get("provenance", {}).get("stop_threshold", DEFAULT_STOP_THRESHOLD)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise PolicyFileError(f"the policy's recorded stop_threshold {value!r} is not in [0, 1]")
    return float(value)


# Settings that change what the policy sees or what its actions do: they must match training.
_OBSERVATION_FIELDS = ("max_delta", "height_diff_scale_mm", "observation", "depth_image_size")
_SAND_FIELDS = ("grid_shape", "cell_size", "h0", "tool_size")


def shipped_policies_for(env: EnvConfig) -> list[str]:
    """Names of the shipped policies trained on ``env``'s sand model and height source."""
    from sandshape.sim import SandConfig

    found = []
    for path in shipped_policies():
        try:
            trained = read_header(path)["env_config"]
            model = SandConfig.from_record(trained["sand"]).model_name
        except (PolicyFileError, ConfigError, KeyError, TypeError):
            continue  # a file this version cannot read offers nothing here
        if model == env.sand.model_name and trained.get("height_source") == env.height_source:
            found.append(path.stem)
    return found


class RlStrategy(Strategy):
    """A trained policy (``sandshape train``) as a strategy for the harness.

    Parameters
    ----------
    config : RlConfig, optional
        Which policy file (a path, or the name of a shipped policy) and how to act.
    policy : LoadedPolicy, optional
        An already loaded policy (training's validation passes a snapshot of the network it
        trains); overrides ``config.path``.
    """

    name = "rl"
    config_class = RlConfig

    def __init__(self, config: RlConfig | None = None, policy: LoadedPolicy | None = None) -> None:
        super().__init__()
        self.config = config or RlConfig()
        if policy is None and not self.config.path and not DEFAULT_POLICY.is_file():
            raise PolicyFileError(
                f"no trained policy is shipped at {DEFAULT_POLICY}; train one with "
                "'sandshape train' and pass its policy file"
            )
        self.policy = policy or load_policy(policy_path(self.config.path or DEFAULT_POLICY))
        self._rngs: tuple[np.random.Generator, ...] = ()

    def reset(self, batch: EpisodeBatch, obs: dict[str, np.ndarray]) -> None:
        trained = self.policy.spec.env_config
        env = batch.config
        for name in _OBSERVATION_FIELDS:
            if getattr(env, name) != getattr(trained, name):
                raise ConfigError(
                    f"policy {self.policy.path.name} was trained with {name}="
                    f"{getattr(trained, name)}, the environment has {getattr(env, name)}"
                )
        if env.height_source != trained.height_source:
            # the same observation on another sensor: the paper's H^R against H^P comparison
            warnings.warn(
                f"policy {self.policy.path.name} was trained on {trained.height_source} "
                f"heights and runs on {env.height_source} heights",
                stacklevel=2,
            )
        if env.sand.model_name != trained.sand.model_name:
            # a policy may be tried on another sand model (how it transfers is a result), but
            # it was not trained for it and usually leaves more error there
            fitting = shipped_policies_for(env)
            hint = f"; trained for it: {', '.join(fitting)} (rl:NAME)" if fitting else ""
            warnings.warn(
                f"policy {self.policy.path.name} was trained on sand model "
                f"{trained.sand.model_name} and runs on sand model {env.sand.model_name}{hint}",
                stacklevel=2,
            )
        for name in _SAND_FIELDS:
            if tuple(np.atleast_1d(getattr(env.sand, name))) != tuple(
                np.atleast_1d(getattr(trained.sand, name))
            ):
                raise ConfigError(
                    f"policy {self.policy.path.name} was trained with sand {name}="
                    f"{getattr(trained.sand, name)}, the environment has {getattr(env.sand, name)}"
                )
        self._rngs = batch.rngs
        self._env = env
        self.horizon = np.full(batch.size, env.max_steps, dtype=np.int64)
        self.base = None
        if self.policy.spec.residual is not None:
            self.base = BaseActions(self.policy.spec.residual)
            self.base.reset(batch, obs)
            # never shorter than the base planner's own episode: a zero correction is the planner
            self.horizon = np.maximum(self.horizon, self.base.planner.horizon)
        if self.policy.spec.head is not None:
            from sandshape.planners.mpc.strategy import LIFT_RESERVE

            threshold = self.config.stop_threshold
            if threshold is None:
                threshold = recorded_stop_threshold(self.policy.header)
            self.stop_rule = StopRule(batch.size, env.max_steps, LIFT_RESERVE, threshold)

    stop_rule: StopRule | None = None
    """A binned policy's absorbing stop (:class:`StopRule`), else None."""
    base: BaseActions | None = None
    """A residual policy's base planner (:class:`~sandshape.policy.residual.BaseActions`),
    else None."""

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self.stop_rule is not None:
            return self._act_binned(obs)
        noise = None
        if not self.config.deterministic:  # each episode's own generator: reproducible
            noise = np.stack([rng.standard_normal(3) for rng in self._rngs])
        actions = self.policy.network.act(obs, noise)
        if self.base is not None:
            scale = self.policy.spec.residual.scale  # type: ignore[union-attr]
            actions = compose(self.base.act(obs), actions, scale)
        return actions

    def _act_binned(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The most probable bins (or a draw from them), lifting out for good once stopped."""
        rule = self.stop_rule
        assert rule is not None  # a binned policy's reset made it
        lift = lift_actions(obs["ee_pos"], self._env)
        if rule.stopped.all():  # every episode has stopped: no forward pass
            return rule.apply(lift, np.ones(len(lift)), lift)
        network = self.policy.network
        if self.config.deterministic:
            actions, stop = network.decide(obs)
        else:
            logits, stop_logit = network(obs)
            stop = sigmoid(stop_logit.astype(np.float64))
            actions = self._sample_bins(softmax(logits))
        return rule.apply(actions, stop, lift)

    def _sample_bins(self, probs: np.ndarray) -> np.ndarray:
        """One bin of each axis drawn from ``probs`` ``(B, 3, bins)`` with each episode's own
        generator: its action value ``(B, 3)``."""
        draws = np.stack([rng.uniform(size=3) for rng in self._rngs])
        index = (probs.cumsum(axis=-1) < draws[..., None]).sum(axis=-1)
        head = self.policy.spec.head
        assert head is not None  # only a binned policy samples bins
        centres = head.centres()
        return centres[np.minimum(index, centres.size - 1)]


class StopRule:
    """The run-time stop of a binned policy: absorbing, like the MPC planner's.

    Once the stop probability passes ``threshold`` (or the episode is ``reserve`` steps from
    its end), the tool lifts out at full speed up to ``top`` and stays there for the rest of
    the episode, whatever the policy says later.

    Parameters
    ----------
    size : int
        Episodes in the batch.
    max_steps : int
        Episode length [steps].
    reserve : int
        Steps kept at the end to lift out.
    threshold : float
        Stop probability that stops.
    """

    def __init__(self, size: int, max_steps: int, reserve: int, threshold: float = 0.5) -> None:
        self.stopped = np.zeros(size, dtype=bool)
        self.max_steps = max_steps
        self.reserve = reserve
        self.threshold = threshold
        self.t = 0

    def apply(self, actions: np.ndarray, stop_prob: np.ndarray, lift: np.ndarray) -> np.ndarray:
        """Actions ``(B, 3)`` with the stopped episodes lifting: ``lift`` ``(B, 3)`` is each
        episode's lift-out action."""
        self.stopped |= stop_prob > self.threshold
        if self.t >= self.max_steps - self.reserve:
            self.stopped[:] = True
        self.t += 1
        return np.where(self.stopped[:, None], lift, actions)
