"""Settings of the ``dagger`` recipe: MPC as the teacher of a binned policy with a stop.

A frozen dataclass of plain values, so that it round-trips through a run's ``config.json``
(``--resume``) and a policy file's header.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from sandshape.env.config import EnvConfig
from sandshape.episodes.methods import make_strategy
from sandshape.episodes.strategy import Strategy, Teacher
from sandshape.errors import ConfigError
from sandshape.policy.spec import HeadSpec
from sandshape.rl.config import check_fields, check_hold_out_family, encoder_spec
from sandshape.sim import SandConfig

RECIPE = "dagger"
"""The recipe's name (``sandshape train --recipe dagger``), recorded in config and policy files."""

#: Inclusive bounds of the numbers: far beyond any useful run, low enough that a typo (or a
#: crafted config.json) cannot ask for terabytes or years.
DAGGER_BOUNDS: dict[str, tuple[float, float]] = {
    "rounds": (1, 1000),
    "first_episodes": (1, 10**6),
    "episodes": (1, 10**6),
    "steps": (1, 10**10),
    "envs": (1, 4096),
    "seed": (0, 2**63 - 1),
    "bins": (3, 201),
    "label_sigma": (0.0, 10.0),
    "batch_size": (1, 65536),
    "learning_rate": (1e-8, 1.0),
    "fit_epochs": (0.0, 1000.0),
    "max_fit_steps": (0, 10**7),
    "min_fit_steps": (0, 10**7),
    "stop_weight": (0.0, 100.0),
    "stop_pos_weight": (0.0, 1000.0),
    "noise": (0.0, 10.0),
    "eval_episodes": (1, 10**5),
    "val_fraction": (0.0, 1.0),
    "torch_threads": (1, 1024),
}


@dataclass(frozen=True)
class DaggerConfig:
    """One ``dagger`` run: rounds of rollouts labelled by the teacher, aggregated, refitted.

    Parameters
    ----------
    teacher : str
        The labelling planner as a method spec; "mpc:oracle=true" plans on the true simulator
        state of the training boxes (allowed in training: the learner never sees it).
    rounds : int
        Rounds, including round 0 (the teacher's own rollouts).
    first_episodes : int
        Episodes of round 0, rounded up to whole batches of ``envs``.
    episodes : int
        Episodes of each later round (the learner drives, the teacher labels every state it
        visits until the learner stops).
    steps : int
        Cap on the environment steps of all rounds together: the steps left are shared evenly
        by the rounds left (each runs at least one batch of ``envs`` episodes).
    envs : int
        Boxes rolled out together in one batched core.
    seed : int
        Seed of the network and the training episodes.
    encoder : str
        Encoder name (``sandshape.rl.config.ENCODERS``); "patch" sees every cell.
    net_arch : tuple of int
        Hidden layers of the head.
    bins, label_sigma : int, float
        The head (:class:`~sandshape.policy.spec.HeadSpec`).
    batch_size : int
        States per gradient step.
    learning_rate : float
        Adam step size.
    fit_epochs : float
        Passes over the aggregated labels per round (the network is refitted warm).
    min_fit_steps, max_fit_steps : int
        Bounds of the gradient steps per round (and never more than 100 passes over the
        labels, for a smoke run's few).
    stop_weight : float
        Weight of the stop's cross-entropy against the action bins'.
    stop_pos_weight : float
        Weight of the (rare) "stop" states in the stop's cross-entropy (1: plain).
    noise : float
        Std of Gaussian noise on the learner's executed moves in rounds after 0 (0: none).
    eval_episodes : int
        Validation episodes (paired, from the held-out training goals) after every round.
    val_fraction : float
        Share of each family of the training goals held out for validation, by whole groups
        of near-duplicates (:func:`sandshape.goals.split.split_apart`; the split is the same
        for every seed).
    hold_out_family : str
        A goal family left out of training and validation ("": none), for a
        leave-one-family-out generalisation run.
    height_source, robot : str
        What the learner observes and what moves the tool (``EnvConfig`` names and options).
    sand_model : str
        The sand model trained on (``"v2"``, ``"v3"``; ``SandConfig.of``).
    torch_threads : int
        Intra-op threads of torch.
    """

    teacher: str = "mpc:oracle=true"
    rounds: int = 6
    first_episodes: int = 512
    episodes: int = 256
    steps: int = 10**9
    envs: int = 64
    seed: int = 0
    encoder: str = "patch"
    net_arch: tuple[int, ...] = (256, 256)
    bins: int = 21
    label_sigma: float = 0.75
    batch_size: int = 256
    learning_rate: float = 1e-3
    fit_epochs: float = 8.0
    min_fit_steps: int = 600
    max_fit_steps: int = 1500
    stop_weight: float = 1.0
    stop_pos_weight: float = 1.0
    noise: float = 0.0
    eval_episodes: int = 100
    val_fraction: float = 0.1
    hold_out_family: str = ""
    height_source: str = "privileged"
    robot: str = "kinematic"
    sand_model: str = "v2"
    torch_threads: int = 1

    def __post_init__(self) -> None:
        check_fields(self, DAGGER_BOUNDS)
        object.__setattr__(self, "net_arch", tuple(self.net_arch))
        if not 0.0 < self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        check_hold_out_family(self.hold_out_family)
        if self.min_fit_steps > self.max_fit_steps:
            raise ConfigError("min_fit_steps must be <= max_fit_steps")
        encoder_spec(self.encoder)
        self.head()
        self.env_config()
        make_teacher(self.teacher)  # an unknown planner or option fails here

    def head(self) -> HeadSpec:
        """The policy's action head."""
        return HeadSpec("bins", self.bins, self.label_sigma)

    def env_config(self) -> EnvConfig:
        """The environment the policy learns in (its reward settings are unused)."""
        return EnvConfig(
            height_source=self.height_source,
            robot=self.robot,
            sand=SandConfig.of(self.sand_model),
        )

    def round_episodes(self, round_index: int) -> int:
        """Planned episodes of a round, in whole batches of ``envs``."""
        wanted = self.first_episodes if round_index == 0 else self.episodes
        return -(-wanted // self.envs) * self.envs

    def to_dict(self) -> dict[str, Any]:
        data = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}
        return {"recipe": RECIPE, **data}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DaggerConfig:
        data = dict(data)
        if data.pop("recipe", RECIPE) != RECIPE:
            raise ConfigError("not a dagger run's configuration")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown dagger options {unknown}")
        return cls(**data)


def make_teacher(spec: str) -> Strategy:
    """The teacher of method ``spec``: a fresh strategy that labels states
    (:class:`~sandshape.episodes.Teacher`); ConfigError for one that cannot."""
    teacher = make_strategy(spec)
    if not isinstance(teacher, Teacher):
        raise ConfigError(
            f"the dagger teacher must be a method that labels states (defines label(obs, "
            f"active), as mpc does); {spec!r} does not"
        )
    return teacher
