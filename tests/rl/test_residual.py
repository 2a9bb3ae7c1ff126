"""Residual RL on B-CPP: step 0 is B-CPP, the file names its base, the runtime composes."""

import numpy as np
import pytest
from rl_helpers import tiny_config
from typer.testing import CliRunner

from sandshape.cli import app
from sandshape.errors import ConfigError, PolicyFileError
from sandshape.goals import GoalSet, generate_goal_set
from sandshape.planners.bcpp import BcppConfig, BcppStrategy
from sandshape.policy.file import RESIDUAL_VERSION, load_policy, read_header
from sandshape.policy.residual import ResidualSpec, compose
from sandshape.policy.strategy import RlConfig, RlStrategy
from sandshape.rl.train import Trainer, build_model
from sandshape.rl.validation import validate


@pytest.fixture(scope="module")
def goals():
    parts = [generate_goal_set(f, 4, seed=11, split="train") for f in ("rectangle", "l", "polygon")]
    return GoalSet.from_goals([g for part in parts for g in part])


def residual_config(**overrides):
    options = dict(
        algo="tqc",
        residual_base="bcpp:tool_depth=lowest",
        residual_scale=0.5,
        bc_steps=0,
        critic_warmup=10,
        demos=8,
    )
    options.update(overrides)
    return tiny_config(**options)


@pytest.fixture(scope="module")
def residual_run(tmp_path_factory, goals):
    out = tmp_path_factory.mktemp("residual")
    trainer = Trainer(residual_config(), out, goals=goals, progress=False)
    return out, trainer, trainer.run()


def test_the_spec_refuses_a_base_that_does_not_plan_ahead_and_bad_scales():
    with pytest.raises(ConfigError, match="plan"):
        ResidualSpec("rand")
    for scale in (0.0, -1.0, 3.0, True):
        with pytest.raises(ConfigError, match="scale"):
            ResidualSpec("bcpp", scale)
    with pytest.raises(ConfigError):
        residual_config(residual_base="nonesuch")


def test_compose_adds_the_scaled_correction_and_clips():
    base = np.array([[1.0, 0.0, -0.5], [0.2, -1.0, 0.0]])
    correction = np.array([[1.0, -1.0, 0.5], [0.4, -0.2, 0.0]])
    np.testing.assert_allclose(
        compose(base, correction, 0.5), [[1.0, -0.5, -0.25], [0.4, -1.0, 0.0]]
    )


@pytest.mark.slow
def test_step_zero_scores_exactly_as_bcpp(goals):
    """The zero-initialised correction reproduces B-CPP on every episode, to the bit, and a
    correction does change the outcome (the composition is not B-CPP by accident)."""
    from sandshape.env import SandShapingVecEnv
    from sandshape.rl.actor import snapshot
    from sandshape.rl.residual import ResidualVecEnv, zero_correction
    from sandshape.rl.train import policy_spec

    config = residual_config()
    env_config = config.env_config()
    vec = SandShapingVecEnv(config.envs, env_config, goals=goals)
    model = build_model(config, ResidualVecEnv(vec, config.residual()), None)
    zero_correction(model, 0.1)
    policy = snapshot(model.actor, policy_spec(config))
    assert policy.spec.residual == ResidualSpec("bcpp:tool_depth=lowest", 0.5)
    ours = validate(RlStrategy(RlConfig(), policy=policy), goals, env_config, 12, seed=3)
    bcpp = validate(BcppStrategy(BcppConfig()), goals, env_config, 12, seed=3, method="bcpp")
    for name in ("height_diff_mm", "changed_pct", "execution_steps"):
        assert ours[name] == bcpp[name], name
    weights = dict(policy.weights)
    weights["mu.bias"] = np.array([0.0, 0.0, -1.0], dtype=np.float32)  # push down: dig in
    pushed = type(policy)(policy.spec, {}, policy.path, weights)
    other = validate(RlStrategy(RlConfig(), policy=pushed), goals, env_config, 12, seed=3)
    assert other["height_diff_mm"] != bcpp["height_diff_mm"]


@pytest.mark.slow
def test_a_residual_run_starts_at_bcpp_and_writes_a_residual_policy_file(residual_run):
    out, trainer, result = residual_run
    assert result.steps == 160 and not result.interrupted
    first = result.history[0]
    assert first["updates"] == 10  # the critic warmed up, the actor did not move
    for name in ("height_diff_mm", "changed_pct", "execution_steps"):
        assert first[name] == result.reference[name], name
    # the demonstrations are B-CPP's own episodes in the residual MDP: zero corrections
    buffer = trainer.model.replay_buffer
    # the warm start scaled to the run's 160 steps: 4 episodes (one row of 4 envs), 40 steps
    assert buffer.demo_rows == 40
    assert not buffer.actions[: buffer.demo_rows].any()
    assert not buffer.labels[: buffer.demo_rows].any()
    assert buffer.rewards[: buffer.demo_rows].any()
    # training moved the actor off zero
    assert any(h["height_diff_mm"] != first["height_diff_mm"] for h in result.history[1:])
    header = read_header(out / "policy.safetensors")
    assert header["version"] == RESIDUAL_VERSION
    assert header["residual"] == {"base": "bcpp:tool_depth=lowest", "scale": 0.5}
    assert header["provenance"]["demonstrations"]["demonstrator"] == "bcpp:tool_depth=lowest"
    policy = load_policy(out / "best.safetensors")
    assert policy.spec.residual == ResidualSpec("bcpp:tool_depth=lowest", 0.5)


@pytest.mark.slow
def test_evaluate_runs_a_residual_file_in_numpy_as_validation_did(residual_run, goals):
    out, trainer, result = residual_run
    best = out / "best.safetensors"  # written at its validation (the last file saves later)
    env_config = load_policy(best).spec.env_config
    again = validate(
        RlStrategy(RlConfig(path=str(best))),
        trainer.val_goals,
        env_config,
        4,
        seed=0,
    )
    for name in ("height_diff_mm", "changed_pct", "execution_steps"):
        assert again[name] == pytest.approx(trainer.best[name], abs=1e-9), name
    runner = CliRunner()
    ran = runner.invoke(
        app, ["evaluate", "--method", f"bcpp,rl:{best}", "--episodes", "2", "--no-progress"]
    )
    assert ran.exit_code == 0, ran.output
    assert "BCPP" in ran.output and "RL (TQC)" in ran.output


def test_a_file_that_calls_a_binned_policy_residual_is_refused(tmp_path):
    import json

    from sandshape.policy.file import PolicySpec

    spec = PolicySpec.from_dict
    header = json.loads(json.dumps(_residual_header()))
    header["residual"] = {"base": "rand", "scale": 0.5}
    with pytest.raises(PolicyFileError, match="plan"):
        spec(header)
    header = _residual_header()
    header["version"] = 1  # a residual read as a plain actor would run its correction raw
    with pytest.raises(PolicyFileError, match="version"):
        spec(header)


def _residual_header() -> dict:
    from sandshape.rl.train import policy_spec

    spec = policy_spec(residual_config())
    return {"format": "sandshape-policy", "version": spec.version, **spec.to_dict()}


def test_the_residual_recipe_is_reachable_from_the_command_line(tmp_path):
    ran = CliRunner().invoke(
        app, ["train", "--recipe", "residual", "--preset", "fast", "--out", str(tmp_path / "r")]
    )
    assert ran.exit_code != 0 and "residual preset" in ran.output


def test_the_base_keeps_its_schedule_under_a_correction(goals, monkeypatch):
    """A constant sideways correction keeps the tool a centimetre off each of B-CPP's
    waypoints: the follower alone would wait at its first one, above the sand, for good; on
    B-CPP's schedule the base moves on and the tool shapes the goal."""
    import sandshape.policy.residual as residual
    from sandshape.episodes.draw import paired_episodes
    from sandshape.episodes.metrics import episode_metrics
    from sandshape.episodes.run import rollout
    from sandshape.episodes.strategy import Strategy

    env_config = residual_config().env_config()

    class Pushed(Strategy):
        def reset(self, batch, obs):
            self.base = residual.BaseActions(ResidualSpec("bcpp:tool_depth=lowest", 0.5))
            self.base.reset(batch, obs)
            self.horizon = np.full(batch.size, env_config.max_steps)

        def act(self, obs):
            sideways = np.tile([0.2, 0.2, 0.0], (len(self.horizon), 1))
            return compose(self.base.act(obs), sideways, 0.5)

    drawn = paired_episodes("rl", goals, np.arange(8), 0, env_config)

    def changed() -> float:
        ran = rollout(Pushed(), drawn.batch, drawn.sensor_rngs)
        return float(episode_metrics(drawn.batch, ran)["changed_pct"].mean())

    assert changed() > 90.0
    monkeypatch.setattr(residual, "LATE_STEPS", 10**9)  # the follower alone
    assert changed() == 0.0
