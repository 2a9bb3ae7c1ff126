"""Training: one batched VecEnv, an SB3 off-policy learner, B-CPP warm start, validation.

The learner is the bottleneck on a CPU (tens of gradient steps per second against tens of
thousands of simulator steps), so a run is organised around gradient steps: many envs in one
VecEnv, a chosen update-to-data ratio, a compact replay buffer, and optionally B-CPP
demonstrations that are cloned into the actor, evaluated by the critic with the actor frozen,
and kept in a reserved part of the replay buffer while off-policy learning continues.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnvWrapper

from sandshape.atomic import write_text_atomic
from sandshape.env import SandShapingVecEnv
from sandshape.env.sand_env import load_default_goals
from sandshape.episodes.metrics import PAPER_METRICS
from sandshape.errors import ConfigError, PolicyFileError, Terminated, raise_terminated
from sandshape.goals import GoalSet
from sandshape.goals.split import split_apart
from sandshape.planners.bcpp import BcppStrategy
from sandshape.policy.algos import algorithm, algorithm_of
from sandshape.policy.file import LoadedPolicy, PolicySpec
from sandshape.policy.strategy import RlConfig, RlStrategy
from sandshape.provenance import git_revision
from sandshape.rl import checkpoint as ckpt
from sandshape.rl.actor import save_policy, snapshot
from sandshape.rl.buffer import CompactReplayBuffer
from sandshape.rl.config import TrainConfig, encoder_spec
from sandshape.rl.curve import plot_learning_curve
from sandshape.rl.demos import DemoStats, collect_demonstrations
from sandshape.rl.encoders import policy_kwargs
from sandshape.rl.residual import ResidualVecEnv, collect_base_rollouts, zero_correction
from sandshape.rl.validation import validate

BEST_POLICY = "best.safetensors"
LAST_POLICY = "policy.safetensors"
CONFIG_FILE = "config.json"
HISTORY_FILE = "history.json"
CURVE_FILE = "learning_curve.png"


class ScaledReward(VecEnvWrapper):
    """Multiplies rewards by a constant before the learner sees them."""

    def __init__(self, venv, scale: float) -> None:
        super().__init__(venv)
        self.scale = scale

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        return obs, reward * np.float32(self.scale), done, infos


class _FrozenOptimizer(torch.optim.Optimizer):
    """Stands in for the actor's optimiser while the critic warms up: steps change nothing."""

    def __init__(self, params) -> None:
        super().__init__(params, {"lr": 0.0})

    def step(self, closure=None):  # noqa: D102
        return None


def peak_rss_gb() -> float:
    """Peak resident memory of this process so far [GB] (Linux reports kB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6


def build_model(config: TrainConfig, env, tensorboard: Path | None):
    """The SB3 model of ``config`` on ``env`` (a VecEnv), with the compact replay buffer."""
    extra: dict[str, Any] = {"n_critics": config.n_critics}
    algo_kwargs: dict[str, Any] = {}
    algo = algorithm(config.algo)
    if algo.quantiles:
        extra["n_quantiles"] = config.n_quantiles
        algo_kwargs["top_quantiles_to_drop_per_net"] = config.top_quantiles_to_drop
    if algo.entropy:
        algo_kwargs["ent_coef"] = config.ent_coef
    noise = None
    # a residual's stochastic actor explores with its own std (started at action_noise by
    # zero_correction): added noise on top would drown the planner it starts as
    if config.action_noise > 0 and not (config.residual() and algo.stochastic):
        noise = NormalActionNoise(np.zeros(3), np.full(3, config.action_noise))
    model = algo.model_class()(
        "MultiInputPolicy",
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        train_freq=(config.train_freq, "step"),
        gradient_steps=config.gradient_steps,
        action_noise=noise,
        replay_buffer_class=CompactReplayBuffer,
        policy_kwargs=policy_kwargs(
            encoder_spec(config.encoder), config.algo, config.net_arch, **extra
        ),
        seed=config.seed,
        device="cpu",
        verbose=0,
        **algo_kwargs,
    )
    if tensorboard is not None:
        model.set_logger(configure(str(tensorboard), ["tensorboard", "csv"]))
    return model


def policy_spec(config: TrainConfig) -> PolicySpec:
    """What a policy file of this run records to rebuild its actor."""
    return PolicySpec(
        config.algo,
        encoder_spec(config.encoder),
        config.net_arch,
        config.env_config(),
        residual=config.residual(),
    )


def behaviour_clone(
    model,
    steps: int,
    batch_size: int,
    rng: np.random.Generator,
    log_std: float,
    lr: float,
    every: int = 0,
    on_progress: Callable[[int, float], None] | None = None,
) -> list[float]:
    """Fit the actor's deterministic action to the demonstrations (mean squared error).

    SAC/TQC actors also learn a state-independent target for their log-std, so that the
    first off-policy episodes explore around the cloned behaviour instead of drowning it.
    ``on_progress(step, mean_loss)`` runs every ``every`` steps (validation, checkpoints).
    """
    actor = model.actor
    actor.set_training_mode(True)
    optimizer = torch.optim.Adam(actor.parameters(), lr=lr)
    losses = []
    for step in range(1, steps + 1):
        loss = cloning_step(model, optimizer, batch_size, rng, log_std)
        losses.append(loss)
        if on_progress is not None and every > 0 and step % every == 0 and step < steps:
            actor.set_training_mode(False)
            on_progress(step, float(np.mean(losses[-every:])))
            actor.set_training_mode(True)
    actor.set_training_mode(False)
    if hasattr(model, "actor_target"):
        model.actor_target.load_state_dict(actor.state_dict())
    return losses


def cloning_step(
    model, optimizer, batch_size: int, rng: np.random.Generator, log_std: float
) -> float:
    """One gradient step of the actor towards the demonstrator's actions; returns the loss."""
    buffer: CompactReplayBuffer = model.replay_buffer
    obs_np, actions_np = buffer.sample_demonstrations(batch_size, rng)
    obs = {k: torch.as_tensor(v) for k, v in obs_np.items()}
    target = torch.as_tensor(actions_np)
    actor = model.actor
    if not algorithm_of(model).stochastic:
        loss = torch.nn.functional.mse_loss(actor(obs), target)
    else:
        mean, log_std_out, _ = actor.get_action_dist_params(obs)
        loss = torch.nn.functional.mse_loss(torch.tanh(mean), target)
        loss = loss + 0.1 * ((log_std_out - log_std) ** 2).mean()
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def warm_up_critic(model, steps: int, batch_size: int) -> None:
    """Gradient steps of the critic on the buffer with the actor frozen."""
    if steps == 0:
        return
    optimizer = model.actor.optimizer
    model.actor.optimizer = _FrozenOptimizer(model.actor.parameters())
    try:
        model.train(gradient_steps=steps, batch_size=batch_size)
    finally:
        model.actor.optimizer = optimizer


@dataclass
class TrainResult:
    """How a run ended."""

    out: Path
    steps: int
    updates: int
    wall_time_s: float
    history: list[dict] = field(default_factory=list)
    reference: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False
    best_policy: Path | None = None
    #: Stopped by SIGTERM (``interrupted`` is then True as well).
    terminated: bool = False
    #: The MPC planner's metrics on the same validation episodes (the dagger recipe), if any.
    teacher_reference: dict[str, float] = field(default_factory=dict)


class _Monitor(BaseCallback):
    """Progress bar, periodic validation + checkpoint, wall-clock limit."""

    def __init__(self, trainer: Trainer) -> None:
        super().__init__()
        self.trainer = trainer
        self.next_eval = 0
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        t = self.trainer
        self.next_eval = (self.model.num_timesteps // t.config.eval_every + 1) * t.config.eval_every
        self.bar = tqdm(
            total=t.config.steps,
            initial=self.model.num_timesteps,
            unit="step",
            disable=not t.progress,
            desc=f"train {t.config.algo}",
            smoothing=0.05,
        )

    def _on_step(self) -> bool:
        t = self.trainer
        self.bar.update(self.model.num_timesteps - self.bar.n)
        t.regularise()
        if self.model.num_timesteps >= self.next_eval:
            self.next_eval += t.config.eval_every
            entry = t.validate_and_save()
            self.bar.set_postfix(
                hd=f"{entry['height_diff_mm']:.2f}", best=f"{t.best['height_diff_mm']:.2f}"
            )
        return not t.out_of_time()

    def _on_training_end(self) -> None:
        if self.bar is not None:
            self.bar.close()


class RunFolder:
    """What every training recipe keeps: its run folder, the train/validation split of the
    goals, the validation history, B-CPP's reference, the best validation and the clock.

    Parameters
    ----------
    config : TrainConfig or DaggerConfig
        The run (its ``seed``, ``val_fraction`` and ``env_config()`` are read here).
    out : pathlib.Path
        Folder for checkpoints, policy files, TensorBoard logs, history and learning curve.
    goals : GoalSet, optional
        Training goals; default the shipped ``goals/train.npz``. A validation split is held
        out of them; the test goals are never used.
    command : str
        The command line, recorded in the policy files.
    progress : bool
        Show a progress bar.
    max_minutes : float
        Wall-time limit of this process [min]; 0 for no limit (what stops at it: the recipe's).
    on_validation : callable, optional
        Called with each validation's history entry after it is saved (a study reports it to
        its engine, see :mod:`sandshape.reproduce`).
    """

    def __init__(
        self,
        config: Any,
        out: Path,
        goals: GoalSet | None = None,
        command: str = "",
        progress: bool = True,
        max_minutes: float = 0.0,
        on_validation: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.config = config
        self.on_validation = on_validation
        self.out = Path(out)
        self.command = command
        self.progress = progress
        self.max_minutes = max_minutes
        goals = goals if goals is not None else load_default_goals("train")
        if config.hold_out_family:
            goals = goals.subset(goals.families != config.hold_out_family)
        self.train_goals, self.val_goals = split_apart(goals, config.val_fraction)
        self.env_config = config.env_config()
        self.history: list[dict] = []
        self.reference: dict[str, float] = {}
        self.best: dict[str, Any] = {"height_diff_mm": float("inf")}
        self.wall_before = 0.0
        self.started = time.perf_counter()
        # the code this process runs: edits to the checkout during the run do not change it
        self.git_revision = git_revision()

    def wall_time(self) -> float:
        """Wall time of the run so far, earlier processes of a resumed run included [s]."""
        return self.wall_before + time.perf_counter() - self.started

    def run_provenance(
        self, metrics: dict[str, float], steps: int, updates: int, **extra: Any
    ) -> dict[str, Any]:
        """What every recipe's policy file records of its run: counts, clock, seed, revision,
        command, settings, the validation and B-CPP's; ``extra`` (the recipe's own keys)
        follows B-CPP's reference."""
        return {
            "steps": steps,
            "gradient_updates": updates,
            "wall_time_s": round(self.wall_time(), 1),
            "seed": self.config.seed,
            "git_revision": self.git_revision,
            "command": self.command,
            "train_config": self.config.to_dict(),
            "validation": {
                **metrics,
                "episodes": self.config.eval_episodes,
                "goals": len(self.val_goals),
            },
            "validation_bcpp": self.reference,
            **extra,
            "torch_threads": torch.get_num_threads(),
            "peak_rss_gb": round(peak_rss_gb(), 2),
            "history": self.history,
        }

    def out_of_time(self) -> bool:
        """Whether this process has used its ``max_minutes``."""
        return self.max_minutes > 0 and time.perf_counter() - self.started > 60 * self.max_minutes


class Trainer(RunFolder):
    """One training run in ``out`` (fresh or resumed), parameters as :class:`RunFolder`'s,
    with ``config`` a :class:`~sandshape.rl.config.TrainConfig`; ``max_minutes`` stops (and
    saves) the run.
    """

    def __init__(self, config: TrainConfig, out: Path, **kwargs: Any) -> None:
        super().__init__(config, out, **kwargs)
        self.demo_info: dict[str, Any] = {}
        self._reg_rng = np.random.default_rng([config.seed, 0xBC])

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def resume(cls, out: Path, steps: int | None = None, **kwargs: Any) -> Trainer:
        """A trainer continuing the run saved in ``out`` (optionally to a new step total)."""
        path = Path(out) / CONFIG_FILE
        if not path.is_file():
            raise ConfigError(f"{out} holds no training run to resume ({CONFIG_FILE} is missing)")
        # Everything resuming reads is checked here, before the (long) setup.
        data = ckpt.read_json(path, "training config")
        if steps is not None:
            data["steps"] = steps
        try:
            config = TrainConfig.from_dict(data)
        except ConfigError as err:  # the file is wrong, not an option: exit 1
            raise PolicyFileError(f"{path}: {err}") from None
        ckpt.read_meta(Path(out))
        if (Path(out) / ckpt.STATE_FILE).is_file():
            ckpt.check_state_file(Path(out) / ckpt.STATE_FILE)
        if (Path(out) / ckpt.BUFFER_FILE).is_file():
            ckpt.check_buffer_file(Path(out) / ckpt.BUFFER_FILE)
        trainer = cls(config, Path(out), **kwargs)
        trainer._resuming = True
        return trainer

    _resuming = False

    def _setup(self):
        cfg = self.config
        torch.set_num_threads(cfg.torch_threads)
        vec = SandShapingVecEnv(cfg.envs, self.env_config, goals=self.train_goals)
        vec.seed(cfg.seed)
        env = ScaledReward(vec, cfg.reward_scale)
        residual = cfg.residual()
        if residual is not None:
            env = ResidualVecEnv(env, residual, cfg.seed)
        self.model = build_model(cfg, env, self.out / "tensorboard")
        if residual is not None:
            # before any update the policy is its base planner (a resumed run loads its own)
            zero_correction(self.model, max(cfg.action_noise, 1e-3))
        self.out.mkdir(parents=True, exist_ok=True)
        if self._resuming:
            meta = ckpt.load_checkpoint(self.model, self.out)
            if cfg.demos and not meta.get("demonstrations"):
                # the warm start records its demonstrations only once it has finished: resumed
                # from here, the run would skip the rest of cloning and the critic warm-up
                raise ConfigError(
                    f"{self.out} was interrupted during its warm start (demonstrations, cloning "
                    "or critic warm-up), which cannot be resumed; run the same command again "
                    "without --resume (into a new --out, or after removing this one)"
                )
            self.history = meta.get("history", [])
            self.reference = meta.get("reference", {})
            self.best = meta.get("best", self.best)
            self.wall_before = float(meta.get("wall_time_s", 0.0))
            self.demo_info = meta.get("demonstrations", {})
            return
        write_text_atomic(self.out / CONFIG_FILE, json.dumps(cfg.to_dict(), indent=1))
        self.reference = validate(
            BcppStrategy(),
            self.val_goals,
            self.env_config,
            cfg.eval_episodes,
            cfg.seed,
            method="bcpp",
        )
        if cfg.demos:
            self._warm_start()
        self.validate_and_save(phase="bc" if cfg.demos else "rl", bc_step=cfg.bc_steps)

    def _warm_start(self) -> None:
        cfg = self.config
        rng = np.random.default_rng([cfg.seed, 0xDE305])
        t0 = time.perf_counter()
        if cfg.residual() is not None:
            # the base planner's own episodes in the residual MDP: zero corrections, labelled
            # zero (the actor starts there, so cloning has nothing to do)
            transitions = collect_base_rollouts(self.model, cfg.demos, rng, cfg.demo_noise)
            rewards = self.model.replay_buffer.rewards[: transitions // cfg.envs]
            episodes = transitions // self.env_config.max_steps
            stats = DemoStats(episodes, transitions, float(rewards.sum() / episodes))
        else:
            stats = collect_demonstrations(
                self.model.replay_buffer,
                self.train_goals,
                self.env_config,
                cfg.demos,
                rng,
                cfg.reward_scale,
                noise=cfg.demo_noise,
                demonstrator=cfg.demonstrator,
            )
        self.model.replay_buffer.reserve_demonstrations()
        self.save(buffer=True)  # the demonstrations, once; later saves during cloning skip them
        t1 = time.perf_counter()
        losses = behaviour_clone(
            self.model,
            0 if cfg.residual() is not None else cfg.bc_steps,
            cfg.bc_batch_size,
            rng,
            float(np.log(max(cfg.action_noise, 1e-3))),
            cfg.bc_learning_rate,
            every=cfg.bc_eval_every,
            on_progress=lambda step, loss: self.validate_and_save(
                phase="bc", bc_step=step, bc_loss=loss, buffer=False
            ),
        )
        self.bc_steps_done = len(losses)
        t2 = time.perf_counter()
        warm_up_critic(self.model, cfg.critic_warmup, cfg.batch_size)
        t3 = time.perf_counter()
        self.demo_info = {
            "demonstrator": cfg.residual_base or cfg.demonstrator,
            "episodes": stats.episodes,
            "transitions": stats.transitions,
            "mean_return_scaled": stats.mean_return,
            "collect_s": t1 - t0,
            "bc_steps": len(losses),
            "bc_final_loss": float(np.mean(losses[-50:] or [0.0])),
            "bc_s": t2 - t1,
            "critic_warmup_steps": cfg.critic_warmup,
            "critic_warmup_s": t3 - t2,
        }
        for key, value in self.demo_info.items():
            self.model.logger.record(f"warm_start/{key}", value)

    def regularise(self) -> None:
        """Cloning steps between RL updates, so that fine-tuning stays near the demonstrator."""
        cfg = self.config
        if not (cfg.bc_regularise and self.model.replay_buffer.demo_rows):
            return
        if self._reg_optimizer is None:
            self._reg_optimizer = torch.optim.Adam(
                self.model.actor.parameters(), lr=cfg.learning_rate
            )
        self.model.actor.set_training_mode(True)
        for _ in range(cfg.bc_regularise):
            cloning_step(
                self.model,
                self._reg_optimizer,
                cfg.batch_size,
                self._reg_rng,
                float(np.log(max(cfg.action_noise, 1e-3))),
            )
        self.model.actor.set_training_mode(False)

    _reg_optimizer = None

    # -- bookkeeping -------------------------------------------------------------------------
    def provenance(self, metrics: dict[str, float]) -> dict[str, Any]:
        return self.run_provenance(
            metrics,
            int(self.model.num_timesteps),
            int(self.model._n_updates),
            demonstrations=self.demo_info,
        )

    def current_policy(self) -> LoadedPolicy:
        return snapshot(self.model.actor, policy_spec(self.config))

    def validate_and_save(self, phase: str = "rl", buffer: bool = True, **extra) -> dict[str, Any]:
        """Validate the current actor, keep the best policy, checkpoint, redraw the curve."""
        strategy = RlStrategy(RlConfig(), policy=self.current_policy())
        metrics = validate(
            strategy, self.val_goals, self.env_config, self.config.eval_episodes, self.config.seed
        )
        entry = {
            "steps": int(self.model.num_timesteps),
            "updates": int(self.model._n_updates),
            "wall_time_s": round(self.wall_time(), 1),
            "phase": phase,
            **extra,
            **metrics,
        }
        self.history.append(entry)
        for key, value in metrics.items():
            self.model.logger.record(f"validation/{key}", value)
        self.model.logger.record("time/wall_s", entry["wall_time_s"])
        self.model.logger.dump(self.model.num_timesteps)
        spec = policy_spec(self.config)
        if metrics["height_diff_mm"] < self.best["height_diff_mm"]:
            self.best = entry
            save_policy(self.out / BEST_POLICY, self.model.actor, spec, self.provenance(metrics))
        self.save(buffer=buffer)
        if self.on_validation is not None:
            self.on_validation(entry)
        return entry

    def save(self, buffer: bool = True) -> None:
        """Checkpoint, last policy, history and learning curve."""
        meta = {
            "history": self.history,
            "reference": self.reference,
            "best": self.best,
            "wall_time_s": self.wall_time(),
            "demonstrations": self.demo_info,
            "command": self.command,
        }
        ckpt.save_checkpoint(self.model, self.out, meta, buffer=buffer)
        last = self.history[-1] if self.history else {}
        metrics = {k: last[k] for k in PAPER_METRICS if k in last}
        save_policy(
            self.out / LAST_POLICY,
            self.model.actor,
            policy_spec(self.config),
            self.provenance(metrics),
        )
        write_text_atomic(
            self.out / HISTORY_FILE,
            json.dumps({"history": self.history, "bcpp": self.reference}, indent=1),
        )
        if self.history:
            plot_learning_curve(
                self.history,
                self.reference,
                self.out / CURVE_FILE,
                title=f"{self.config.algo.upper()} {self.config.reward}, "
                f"{self.config.encoder} encoder",
            )

    # -- the run -----------------------------------------------------------------------------
    def run(self) -> TrainResult:
        """Train until ``config.steps`` transitions, the time limit, or Ctrl-C (then save)."""
        # a study runs trials in worker threads, where only the main thread may set handlers
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, raise_terminated) if main else None
        interrupted = terminated = False
        try:
            try:
                self._setup()
                remaining = self.config.steps - self.model.num_timesteps
                if remaining > 0 and not self.out_of_time():
                    self.model.learn(
                        remaining,
                        callback=_Monitor(self),
                        reset_num_timesteps=False,
                        tb_log_name="run",
                    )
            except KeyboardInterrupt as stop:
                interrupted, terminated = True, isinstance(stop, Terminated)
                if not hasattr(self, "model"):
                    raise
            if self.history and self.history[-1]["steps"] != self.model.num_timesteps:
                self.validate_and_save()
            else:
                self.save(buffer=True)
        finally:
            if main:
                signal.signal(signal.SIGTERM, previous)
            if hasattr(self, "model"):
                # SB3 closes its logger's files (progress.csv, the TensorBoard events) only
                # when asked: left open they are flushed and closed by the garbage collector
                self.model.logger.close()
        best = self.out / BEST_POLICY
        return TrainResult(
            self.out,
            int(self.model.num_timesteps),
            int(self.model._n_updates),
            self.wall_time(),
            self.history,
            self.reference,
            interrupted,
            best if best.is_file() else None,
            terminated,
        )
