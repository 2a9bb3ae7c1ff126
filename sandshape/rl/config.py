"""Training configurations: encoders, algorithm hyperparameters, presets and the paper's variants.

Everything here is a frozen dataclass of plain values, so that a configuration round-trips
through the JSON header of a policy file and through ``--resume``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from sandshape.env.config import EnvConfig, RewardConfig, ShapingReward
from sandshape.errors import ConfigError
from sandshape.policy.algos import algorithm
from sandshape.policy.residual import ResidualSpec
from sandshape.policy.spec import MAX_LAYER_WIDTH, MAX_LAYERS, EncoderSpec
from sandshape.sim import SandConfig

ENCODERS: dict[str, EncoderSpec] = {
    # The paper's gated CNN: two 3 x 3 / stride-2 convolutions (8, 16 channels) per branch.
    "gated": EncoderSpec("gated", (8, 16), (3, 3), (2, 2), 64, 64, 128),
    # ABL-CNN: the same CNN over the three maps stacked, no gate.
    "cnn": EncoderSpec("cnn", (8, 16), (3, 3), (2, 2), 64, 64, 128),
    # CPU default: a 4 x 4 / stride-4 patch layer (16 channels keep the tool's position inside
    # each patch), then 3 x 3 / stride 2: 32 -> 8 -> 4. About half the paper CNN's time.
    "compact": EncoderSpec(velocity_gain=4.0),
    # The compact CNN without the gate (ABL-CNN of the CPU preset).
    "compact-cnn": EncoderSpec(kind="cnn", velocity_gain=4.0),
    # ABL-IMG: the paper CNN over the depth image, another over the masks, no gate.
    "img": EncoderSpec("img", (8, 16), (3, 3), (2, 2), 64, 64, 128),
    # ABL-IMG of the CPU preset: the compact CNN's layers (a 64 x 36 image -> 16 x 9 -> 8 x 5).
    "compact-img": EncoderSpec(kind="img", velocity_gain=4.0),
    # The DAgger encoder: an unpadded 4 x 4 / stride-4 patch layer with 32 channels (each
    # channel a linear map of 16 cells, so the first layer sees every 1 cm cell, aligned to
    # the grid), then 3 x 3 / stride 2 (padded): 32 -> 8 -> 4.
    "patch": EncoderSpec(
        channels=(32, 64),
        kernels=(4, 3),
        strides=(4, 2),
        paddings=(0, 1),
        map_features=128,
        ee_features=64,
        features_dim=256,
        velocity_gain=4.0,
    ),
}
# The patch encoder plus a 32 x 32-cell window centred on the tool (the whole box for a tool in
# the middle, half of it for one at an edge).
ENCODERS["ego"] = replace(ENCODERS["patch"], ego_window=32)
"""Encoders by ``--encoder`` name."""


def encoder_spec(name: str) -> EncoderSpec:
    """The named encoder; raises ConfigError on an unknown name."""
    if name not in ENCODERS:
        raise ConfigError(f"unknown encoder {name!r}; choose from " + ", ".join(ENCODERS))
    return ENCODERS[name]


#: Inclusive bounds of TrainConfig's numbers: each far beyond any useful run, low enough that
#: a typo (or a crafted config.json) cannot ask for terabytes or run for years.
TRAIN_BOUNDS: dict[str, tuple[float, float]] = {
    "steps": (1, 10**10),
    "envs": (1, 4096),
    "seed": (0, 2**63 - 1),
    "buffer_size": (1, 10**8),
    "batch_size": (1, 65536),
    "learning_rate": (0.0, 1.0),
    "gamma": (0.0, 1.0),
    "tau": (0.0, 1.0),
    "learning_starts": (0, 10**10),
    "train_freq": (1, 10**6),
    "gradient_steps": (0, 10**4),
    "action_noise": (0.0, 10.0),
    "n_critics": (1, 64),
    "n_quantiles": (1, 1024),
    "top_quantiles_to_drop": (0, 1024),
    "reward_scale": (0.0, 1e6),
    "torch_threads": (1, 1024),
    "demos": (0, 10**6),
    "bc_steps": (0, 10**8),
    "bc_batch_size": (1, 65536),
    "bc_learning_rate": (0.0, 1.0),
    "bc_eval_every": (0, 10**10),
    "bc_regularise": (0, 10**8),
    "demo_noise": (0.0, 10.0),
    "critic_warmup": (0, 10**8),
    "eval_every": (1, 10**10),
    "eval_episodes": (1, 10**5),
    "val_fraction": (0.0, 1.0),
    "residual_scale": (0.0, 2.0),
}


def check_hold_out_family(family: str) -> None:
    """Refuse a ``hold_out_family`` that names no goal family ("" holds none out)."""
    from sandshape.goals.families import family_names

    if family and family not in family_names():
        raise ConfigError(
            f"unknown goal family {family!r} to hold out; choose from {', '.join(family_names())}"
        )


def check_fields(config: Any, bounds: dict[str, tuple[float, float]]) -> None:
    """Types and ``bounds`` of every field of a training config dataclass (and its
    ``net_arch``), each failure one line with the field, value and bound (a config.json of a
    checkpoint comes through here, so nothing may be taken on trust)."""
    hints = {"int": int, "float": float, "str": str, "bool": bool}
    for item in fields(config):
        value = getattr(config, item.name)
        kind = hints.get(str(item.type))
        if kind is bool and not isinstance(value, bool):
            raise ConfigError(f"{item.name} must be true or false, got {value!r}")
        if kind is str and not isinstance(value, str):
            raise ConfigError(f"{item.name} must be text, got {value!r}")
        if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
            raise ConfigError(f"{item.name} must be an integer, got {value!r}")
        if kind is float and (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            raise ConfigError(f"{item.name} must be a finite number, got {value!r}")
        if item.name in bounds:
            low, high = bounds[item.name]
            if not low <= value <= high:
                bounds = ", ".join(
                    f"{b:g}" if isinstance(b, float) else str(b) for b in (low, high)
                )
                raise ConfigError(f"{item.name} must lie in [{bounds}], got {value!r}")
    arch = config.net_arch
    if (
        not isinstance(arch, (list, tuple))
        or not 1 <= len(arch) <= MAX_LAYERS
        or not all(isinstance(w, int) and not isinstance(w, bool) for w in arch)
        or not all(1 <= w <= MAX_LAYER_WIDTH for w in arch)
    ):
        raise ConfigError(
            f"net_arch must be 1 to {MAX_LAYERS} layer widths in [1, {MAX_LAYER_WIDTH}], "
            f"got {arch!r}"[:300]
        )


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Parameters
    ----------
    algo : str
        "tqc", "sac" or "td3".
    reward : str
        Shaping term, "delta" or "progressive" ("prog").
    movement : bool
        Add the goal-area movement reward; False is the NO-M ablation.
    encoder : str
        Name in :data:`ENCODERS`.
    steps : int
        Environment transitions to collect (all envs together).
    envs : int
        Boxes in the one batched VecEnv.
    seed : int
        Seed of the network initialisation and the episode draws.
    buffer_size : int
        Replay capacity [transitions].
    batch_size : int
        Transitions per gradient step.
    learning_rate : float
        Adam step size of actor and critic.
    gamma, tau : float
        Discount and target-network averaging rate.
    net_arch : tuple of int
        Hidden layers of the actor and critic heads.
    learning_starts : int
        Transitions collected before the first gradient step.
    train_freq : int
        VecEnv steps between gradient phases.
    gradient_steps : int
        Gradient steps per phase; the update-to-data ratio is
        ``gradient_steps / (train_freq * envs)``.
    action_noise : float
        Std of the Gaussian exploration noise of TD3 (and of the SAC/TQC demonstrator mix).
    n_critics, n_quantiles, top_quantiles_to_drop : int
        TQC's critics, quantiles per critic and quantiles dropped per critic.
    ent_coef : str
        SAC/TQC entropy coefficient: "auto", "auto_<initial>" or a fixed number.
    reward_scale : float
        Rewards are multiplied by this before they reach the learner (the environment's own
        rewards are hundreds per episode; the critic fits unit-sized values much faster).
    torch_threads : int
        Intra-op threads of torch.
    demos : int
        Episodes of planner demonstrations kept in a reserved part of the replay buffer.
    demonstrator : str
        The planner that demonstrates, as a method spec, e.g. "bcpp:tool_depth=lowest" (the
        default: "lowest" reaches every covered cell and leaves the smallest Height Diff of the
        three depth rules on the training goals) or "mpc:preset=fast" (see
        :func:`sandshape.rl.demos.make_demonstrator`).
    bc_steps : int
        Behaviour-cloning gradient steps of the actor on the demonstrations before RL.
    bc_batch_size : int
        Transitions per behaviour-cloning step.
    bc_learning_rate : float
        Adam step size of behaviour cloning.
    bc_eval_every : int
        Behaviour-cloning steps between validations (0: only at the end).
    bc_regularise : int
        Cloning steps of the actor on the demonstrations per VecEnv step during RL (0: none):
        without them off-policy updates pull a cloned actor away from the demonstrator
        within a thousand updates, long before the critic is good enough to improve on it.
    demo_noise : float
        Std of the noise on the executed actions of half of the demonstration episodes.
    critic_warmup : int
        Gradient steps on the demonstrations with the actor frozen before RL starts, so the
        critic knows the cloned policy's values before it steers the actor.

        The warm start (``demos``, ``bc_steps``, ``critic_warmup``) of a run built by
        :func:`variant_config` is scaled to its budget (:func:`scale_warm_start`): at most as
        many demonstration transitions as the run collects itself (``steps``), and at most
        as many cloning steps, and as many critic warm-up steps, as the run makes RL
        updates. A long run keeps its settings exactly.
    eval_every : int
        Transitions between validations.
    eval_episodes : int
        Validation episodes (paired, from the validation split of the training goals).
    val_fraction : float
        Share of each family of the training goals held out for validation, by whole groups
        of near-duplicates (:func:`sandshape.goals.split.split_apart`; the split is the same
        for every seed).
    hold_out_family : str
        A goal family left out of training and validation ("": none), for a
        leave-one-family-out generalisation run.
    height_source : str
        What the policy observes, with its options: "privileged" or e.g.
        "reconstructed:noise=on" (``EnvConfig.height_source`` and its options).
    robot : str
        What moves the tool, with its options: "kinematic" or e.g. "ur5e:kp=300".
    sand_model : str
        The sand model trained on (``"v2"``, ``"v3"``; ``SandConfig.of``).
    observation : str
        The map beside the masks: "height_diff" or "depth_image" (ABL-IMG; needs a
        reconstructed height source, whose camera takes the image).
    residual_base : str
        "" (default): the actor's action is executed. A planner's method spec (e.g.
        "bcpp:tool_depth=lowest"): residual RL, the actor's action is a correction added to
        that planner's action (:mod:`sandshape.rl.residual`), its last layer starts at zero
        so the untrained policy is the planner, and the demonstrations are the planner's own
        episodes with a zero correction.
    residual_scale : float
        A residual's correction weight: the actor's action in [-1, 1] times this is added.
    """

    algo: str = "tqc"
    reward: str = "delta"
    movement: bool = True
    encoder: str = "compact"
    steps: int = 200_000
    envs: int = 32
    seed: int = 0
    buffer_size: int = 100_000
    batch_size: int = 256
    learning_rate: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    net_arch: tuple[int, ...] = (256, 256)
    learning_starts: int = 2_000
    train_freq: int = 1
    gradient_steps: int = 2
    action_noise: float = 0.2
    n_critics: int = 2
    n_quantiles: int = 25
    top_quantiles_to_drop: int = 2
    ent_coef: str = "auto"
    reward_scale: float = 0.01
    torch_threads: int = 1
    demos: int = 0
    demonstrator: str = "bcpp:tool_depth=lowest"
    bc_steps: int = 0
    bc_batch_size: int = 512
    bc_learning_rate: float = 1e-3
    bc_eval_every: int = 2000
    bc_regularise: int = 1
    demo_noise: float = 0.0
    critic_warmup: int = 0
    eval_every: int = 20_000
    eval_episodes: int = 100
    height_source: str = "privileged"
    robot: str = "kinematic"
    sand_model: str = "v2"
    val_fraction: float = 0.1
    hold_out_family: str = ""
    observation: str = "height_diff"
    residual_base: str = ""
    residual_scale: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self, TRAIN_BOUNDS)
        self.residual()  # an unknown base planner or a bad scale fails here
        object.__setattr__(self, "net_arch", tuple(int(v) for v in self.net_arch))
        reward = "progressive" if self.reward == "prog" else self.reward
        try:
            object.__setattr__(self, "reward", ShapingReward(reward).value)
        except ValueError:
            raise ConfigError(f"unknown reward {self.reward!r} (delta, prog)") from None
        algorithm(self.algo)  # unknown -> ConfigError naming the choices
        if (encoder_spec(self.encoder).kind == "img") != (self.observation == "depth_image"):
            raise ConfigError(
                f"encoder {self.encoder!r} does not fit the {self.observation!r} observation: "
                "the depth_image observation goes with an img encoder (img, compact-img), the "
                "height_diff observation with the others"
            )
        self.env_config()  # an unknown height source, robot or option of theirs fails here
        from sandshape.rl.demos import make_demonstrator

        make_demonstrator(self.demonstrator)  # an unknown planner or option fails here
        positive = ("steps", "envs", "buffer_size", "batch_size", "train_freq", "eval_every")
        for name in positive:
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in (
            "learning_starts",
            "gradient_steps",
            "demos",
            "bc_steps",
            "critic_warmup",
            "bc_regularise",
            "bc_eval_every",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ConfigError(f"val_fraction must lie in (0, 1), got {self.val_fraction}")
        check_hold_out_family(self.hold_out_family)
        if self.reward_scale <= 0 or self.learning_rate <= 0:
            raise ConfigError("reward_scale and learning_rate must be > 0")
        if self.demos * 40 >= self.buffer_size:
            raise ConfigError("the demonstrations must leave room in the replay buffer")

    def residual(self) -> ResidualSpec | None:
        """The residual's base planner and scale, or None when the action is executed."""
        if not self.residual_base:
            return None
        return ResidualSpec(self.residual_base, self.residual_scale)

    @property
    def update_to_data(self) -> float:
        """Gradient steps per collected transition."""
        return self.gradient_steps / (self.train_freq * self.envs)

    def env_config(self) -> EnvConfig:
        """The environment this run trains in."""
        return EnvConfig(
            reward=RewardConfig(shaping=self.reward, movement=self.movement),
            height_source=self.height_source,
            robot=self.robot,
            observation=self.observation,
            sand=SandConfig.of(self.sand_model),
        )

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrainConfig:
        data = dict(data)
        depth = data.pop("demo_tool_depth", None)
        if depth is not None and data.get("demonstrator", "bcpp") == "bcpp":
            # files written before the option moved into the method spec
            data["demonstrator"] = f"bcpp:tool_depth={depth}"
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown training options {unknown}")
        return cls(**data)


PRESETS: dict[str, dict[str, Any]] = {
    # The paper's hyperparameters exactly: one env, one gradient step per transition.
    "paper": dict(
        encoder="gated",
        envs=1,
        buffer_size=100_000,
        batch_size=256,
        learning_rate=3e-4,
        gamma=0.99,
        tau=0.005,
        net_arch=(512, 256, 128),
        learning_starts=10_000,
        train_freq=1,
        gradient_steps=1,
        action_noise=0.2,
        reward_scale=1.0,
        torch_threads=1,
        demos=0,
        bc_steps=0,
        bc_regularise=0,
        critic_warmup=0,
    ),
    # CPU preset: compact encoder, 32 envs in one VecEnv, 1/16 update-to-data ratio, B-CPP
    # demonstrations cloned first and kept in the replay buffer, then TD3 fine-tuning with
    # four cloning steps per VecEnv step (TQC and SAC fine-tuning without them, or TQC with
    # one, lost the cloned behaviour within 500 updates in our runs; TD3 with four improved it).
    "fast": dict(
        algo="td3",
        encoder="compact",
        envs=32,
        buffer_size=400_000,
        batch_size=256,
        learning_rate=1e-4,
        net_arch=(256, 256),
        learning_starts=0,
        train_freq=1,
        gradient_steps=2,
        reward_scale=0.01,
        ent_coef="auto_0.01",
        action_noise=0.1,
        torch_threads=1,
        demos=4000,
        bc_steps=8000,
        bc_eval_every=2000,
        bc_regularise=4,
        critic_warmup=1000,
        eval_every=16_000,
    ),
}
"""``--preset`` name -> option overrides of :class:`TrainConfig`."""

# Residual RL on B-CPP (`--recipe residual`): the CPU preset's learner with TQC and the DELTA
# reward, as in the paper's DELTA runs, learning a correction of B-CPP's action (at most half a
# full step per axis) from a zero start, so that step 0 is B-CPP. The demonstrations are B-CPP's
# own episodes in the residual MDP (half with noisy corrections, all labelled zero) for the
# critic to warm up on with the actor frozen; no cloning (the actor already is B-CPP); four
# cloning steps towards the zero correction per VecEnv step keep the actor near B-CPP while the
# critic learns where to leave it (TD3+BC's role).
PRESETS["residual"] = dict(
    PRESETS["fast"],
    algo="tqc",
    reward="delta",
    movement=True,
    buffer_size=200_000,
    demos=1024,
    demo_noise=0.2,
    bc_steps=0,
    eval_every=4_096,
    residual_base="bcpp:tool_depth=lowest",
    residual_scale=0.5,
)

VARIANTS: dict[str, dict[str, Any]] = {
    "DELTA": dict(algo="tqc", reward="delta", movement=True),
    "PROG": dict(algo="tqc", reward="progressive", movement=True),
    "NO-M": dict(algo="tqc", reward="delta", movement=False),
    "ABL-CNN": dict(algo="tqc", reward="delta", movement=True, encoder="cnn"),
    "SAC": dict(algo="sac", reward="delta", movement=True),
    "TD3": dict(algo="td3", reward="delta", movement=True),
    # The depth camera's image and the masks in place of the height difference. The image is
    # int8 in the replay buffer like the height difference (8.8 kB a transition with the masks
    # and the next observation at 64 x 36 px, 0.9 GB at 1e5), so the paper's buffer is kept.
    "ABL-IMG": dict(
        algo="tqc",
        reward="delta",
        movement=True,
        encoder="img",
        observation="depth_image",
        height_source="reconstructed",
    ),
}
"""The paper's variants (its Table I and ablations) as option overrides on a preset."""


def rl_updates(config: TrainConfig) -> int:
    """Gradient steps the RL phase of ``config`` makes: ``gradient_steps`` every ``train_freq``
    VecEnv steps of ``envs`` boxes, once ``learning_starts`` of its ``steps`` are collected."""
    vec_steps = math.ceil(max(config.steps - config.learning_starts, 0) / config.envs)
    return math.ceil(vec_steps / config.train_freq) * config.gradient_steps


def scale_warm_start(config: TrainConfig) -> TrainConfig:
    """``config`` with its warm start no larger than its budget.

    A short run (``sandshape train --steps 300``, a step budget of ``sandshape reproduce``)
    would otherwise spend nearly all its time warming up: the fast preset's 4,000
    demonstration episodes, 8,000 cloning steps and 1,000 critic steps are sized for its
    200,000 steps. The rule:

    - demonstrations: at most ``ceil(steps / max_steps)`` episodes, so no more demonstration
      transitions than the run collects itself (one at least, when there are any; collecting
      them rounds up to whole rows of ``envs`` episodes);
    - cloning steps and critic warm-up steps: each at most :func:`rl_updates`, the gradient
      steps of the run's own RL phase.

    A run whose budget covers its warm start keeps it exactly (every shipped recipe at its
    own length); explicit options are capped alike: a longer warm start needs more steps.
    """
    episode = config.env_config().max_steps
    updates = rl_updates(config)
    demos = min(config.demos, max(1, math.ceil(config.steps / episode)))
    return replace(
        config,
        demos=demos,
        bc_steps=min(config.bc_steps, updates),
        critic_warmup=min(config.critic_warmup, updates),
    )


def variant_config(
    preset: str = "fast", variant: str | None = None, **overrides: Any
) -> TrainConfig:
    """A preset, then a named variant, then explicit overrides (None values are skipped); the
    warm start scaled to the run's budget (:func:`scale_warm_start`)."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose from " + ", ".join(PRESETS))
    options: dict[str, Any] = dict(PRESETS[preset])
    if variant is not None:
        key = variant.upper()
        if key not in VARIANTS:
            raise ConfigError(f"unknown variant {variant!r}; choose from " + ", ".join(VARIANTS))
        encoder = options.get("encoder")
        options.update(VARIANTS[key])
        # ABL-CNN and ABL-IMG swap the gated encoder for theirs of the same layer sizes.
        if key in ("ABL-CNN", "ABL-IMG") and encoder == "compact":
            options["encoder"] = "compact-" + VARIANTS[key]["encoder"]
    options.update({k: v for k, v in overrides.items() if v is not None})
    return scale_warm_start(replace(TrainConfig(), **options))
