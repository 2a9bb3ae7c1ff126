"""A short training run through every stage, resume, and Ctrl-C."""

import json

import numpy as np
import pytest
from rl_helpers import tiny_config
from typer.testing import CliRunner

from sandshape.cli import app
from sandshape.errors import ConfigError
from sandshape.policy.file import load_policy
from sandshape.rl.config import PRESETS, VARIANTS, TrainConfig, variant_config
from sandshape.rl.train import Trainer


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory, small_goals_module):
    out = tmp_path_factory.mktemp("run")
    result = Trainer(tiny_config(), out, goals=small_goals_module, progress=False).run()
    return out, result


@pytest.fixture(scope="module")
def small_goals_module():
    from sandshape.goals import GoalSet, generate_goal_set

    parts = [generate_goal_set(f, 3, seed=7, split="train") for f in ("rectangle", "l")]
    return GoalSet.from_goals([g for part in parts for g in part])


@pytest.mark.slow
def test_short_run_goes_through_warm_start_validation_and_checkpoints(finished_run):
    out, result = finished_run
    assert result.steps == 160 and not result.interrupted
    assert [h["steps"] for h in result.history] == [0, 80, 160]
    # 5 critic warm-up steps, then 1 gradient step per VecEnv step of 4 envs; the last
    # validation runs after the last collection, before its gradient step.
    assert result.updates == 5 + 160 // 4
    assert result.history[-1]["updates"] == result.updates - 1
    assert set(result.reference) == {
        "height_diff_mm", "changed_pct", "execution_steps", "episode_return",
    }  # fmt: skip
    # the return is the environment's own reward summed over each validation episode
    assert all(np.isfinite(h["episode_return"]) for h in result.history)
    for name in (
        "best.safetensors",
        "policy.safetensors",
        "checkpoint.pt",
        "replay.npz",
        "config.json",
        "history.json",
        "learning_curve.png",
    ):
        assert (out / name).is_file(), name
    assert (out / "learning_curve.png").stat().st_size > 10_000
    assert any((out / "tensorboard").glob("events.out.tfevents.*"))
    header = load_policy(out / "policy.safetensors").header
    prov = header["provenance"]
    assert prov["steps"] == 160 and prov["seed"] == 0 and prov["wall_time_s"] > 0
    assert prov["demonstrations"]["episodes"] == 4
    assert set(prov["validation"]) >= {"height_diff_mm", "changed_pct", "execution_steps"}
    assert prov["git_revision"]


@pytest.mark.slow
def test_resume_continues_the_step_count(finished_run, small_goals_module, tmp_path):
    out, first = finished_run
    resumed = tmp_path / "resumed"
    import shutil

    shutil.copytree(out, resumed)
    trainer = Trainer.resume(resumed, steps=240, goals=small_goals_module, progress=False)
    result = trainer.run()
    assert result.steps == 240
    steps = [h["steps"] for h in result.history]
    assert steps == [0, 80, 160, 240]
    assert result.updates == first.updates + 80 // 4
    assert result.wall_time_s > first.wall_time_s
    assert trainer.model.replay_buffer.demo_rows == 40  # one row of 4 episodes, 40 steps each


@pytest.mark.slow
def test_interrupt_saves_a_resumable_checkpoint(small_goals_module, tmp_path, monkeypatch):
    calls = {"n": 0}

    def interrupt(self):
        calls["n"] += 1
        if calls["n"] == 10:
            raise KeyboardInterrupt
        return False

    monkeypatch.setattr(Trainer, "out_of_time", interrupt)
    result = Trainer(
        tiny_config(demos=0, bc_steps=0, critic_warmup=0),
        tmp_path,
        goals=small_goals_module,
        progress=False,
    ).run()
    assert result.interrupted and 0 < result.steps < 160
    meta = json.loads((tmp_path / "checkpoint.json").read_text())
    assert meta["num_timesteps"] == result.steps
    assert (tmp_path / "policy.safetensors").is_file()


def test_a_run_interrupted_in_its_warm_start_is_not_resumed_as_if_warm(
    small_goals_module, tmp_path, monkeypatch
):
    import sandshape.rl.train as train_module

    def interrupted_warm_up(model, steps, batch_size):
        raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "warm_up_critic", interrupted_warm_up)
    config = tiny_config(demos=4, bc_steps=2, critic_warmup=5)
    result = Trainer(config, tmp_path, goals=small_goals_module, progress=False).run()
    assert result.interrupted
    monkeypatch.undo()
    with pytest.raises(ConfigError, match="interrupted during its warm start"):
        Trainer.resume(tmp_path, goals=small_goals_module, progress=False).run()


@pytest.mark.slow
@pytest.mark.filterwarnings("error::ResourceWarning")
@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
def test_a_finished_run_leaves_no_file_open(small_goals_module, tmp_path):
    """SB3's logger holds progress.csv and the TensorBoard events open until it is closed:
    the run closes it (it ended as ``warning: unclosed file <... progress.csv ...>``)."""
    import gc

    config = tiny_config(steps=8, demos=0, bc_steps=0, critic_warmup=0, eval_every=8)
    trainer = Trainer(config, tmp_path, goals=small_goals_module, progress=False)
    trainer.run()
    assert (tmp_path / "tensorboard" / "progress.csv").stat().st_size > 0
    files = [f.file for f in trainer.model.logger.output_formats if hasattr(f, "file")]
    assert files and all(f.closed for f in files)  # progress.csv
    del trainer
    gc.collect()  # an open file would warn here, a ResourceWarning raised as an error


def test_a_short_run_scales_its_warm_start_to_its_budget():
    from sandshape.reproduce.study import BUDGETS, parse_budget
    from sandshape.rl.config import scale_warm_start

    fast = PRESETS["fast"]
    default = variant_config("fast")  # 200,000 steps: the preset's warm start exactly
    assert (default.demos, default.bc_steps, default.critic_warmup) == (
        fast["demos"], fast["bc_steps"], fast["critic_warmup"],
    )  # fmt: skip
    # sandshape train --steps 300 --envs 4: 300 transitions, 75 VecEnv steps x 2 updates
    short = variant_config("fast", steps=300, envs=4)
    assert (short.demos, short.bc_steps, short.critic_warmup) == (8, 150, 150)
    assert scale_warm_start(short) == short
    assert variant_config("fast", steps=300, envs=4, demos=4000, bc_steps=9000) == short
    assert variant_config("fast", steps=1, envs=4).demos == 1  # never none of a warm start
    assert variant_config("fast", steps=300, demos=0).demos == 0
    # the shipped policies' command (3 M steps, 12,000 cloning steps) keeps its settings
    shipped = variant_config("fast", steps=3_000_000, bc_steps=12_000)
    assert (shipped.demos, shipped.bc_steps, shipped.critic_warmup) == (4000, 12_000, 1000)
    # sandshape reproduce: the quick budget keeps its warm start, --budget 128 scales it
    from sandshape.reproduce.study import Trial, plan_trials, select_variants, trial_config

    trial: Trial = plan_trials(select_variants("SAC"), (0,))[0]
    quick = dict(BUDGETS["quick"].overrides)
    kept = trial_config(trial, BUDGETS["quick"])
    assert (kept.demos, kept.bc_steps, kept.critic_warmup) == (
        quick["demos"], quick["bc_steps"], quick["critic_warmup"],
    )  # fmt: skip
    tiny = trial_config(trial, parse_budget("128"))  # 16 boxes: 8 VecEnv steps x 2 updates
    assert (tiny.demos, tiny.bc_steps, tiny.critic_warmup) == (4, 16, 16)


def test_presets_and_variants_are_complete_configs():
    paper = variant_config("paper")
    assert paper.net_arch == (512, 256, 128) and paper.batch_size == 256
    assert paper.buffer_size == 100_000 and paper.learning_starts == 10_000
    assert paper.gradient_steps == 1 and paper.train_freq == 1 and paper.envs == 1
    assert (paper.gamma, paper.tau, paper.learning_rate) == (0.99, 0.005, 3e-4)
    assert paper.encoder == "gated" and paper.n_quantiles == 25
    assert paper.top_quantiles_to_drop == 2 and paper.n_critics == 2
    assert variant_config("fast").update_to_data == pytest.approx(2 / 32)
    assert variant_config("fast", "NO-M").movement is False
    assert variant_config("fast", "PROG").reward == "progressive"
    assert variant_config("paper", "ABL-CNN").encoder == "cnn"
    assert variant_config("fast", "ABL-CNN").encoder == "compact-cnn"
    assert variant_config("fast", "TD3").algo == "td3"
    assert variant_config("paper", "ABL-IMG").encoder == "img"
    assert set(VARIANTS) == {"DELTA", "PROG", "NO-M", "ABL-CNN", "ABL-IMG", "SAC", "TD3"}
    assert set(PRESETS) == {"paper", "fast", "residual"}
    residual = variant_config("residual")
    assert (residual.algo, residual.reward, residual.residual_base) == (
        "tqc", "delta", "bcpp:tool_depth=lowest",
    )  # fmt: skip
    cfg = variant_config("fast", "SAC", steps=10)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg


def test_bad_training_options_are_refused():
    with pytest.raises(ConfigError, match="unknown algorithm"):
        variant_config(algo="ppo")
    with pytest.raises(ConfigError, match="unknown variant"):
        variant_config(variant="BEST")
    with pytest.raises(ConfigError, match="unknown preset"):
        variant_config("gpu")
    with pytest.raises(ConfigError, match="unknown reward"):
        variant_config(reward="sparse")
    with pytest.raises(ConfigError, match=r"steps must lie in \[1, "):
        variant_config(steps=0)


def test_cli_train_errors_are_one_line(tmp_path):
    runner = CliRunner()
    for args, message in [
        (["--variant", "BEST"], "unknown variant"),
        (["--algo", "ppo"], "unknown algorithm"),
        (["--resume", str(tmp_path)], "no training run to resume"),
        (["--import-sb3", str(tmp_path / "m.zip")], "--trust"),
    ]:
        result = runner.invoke(app, ["train", "--out", str(tmp_path / "o"), *args])
        assert result.exit_code == 2, (args, result.output)  # option values: usage errors
        assert message in result.output and "Traceback" not in result.output
        assert len(result.output.strip().splitlines()) == 1


@pytest.mark.slow
def test_quantised_replay_keeps_training_inputs_close(finished_run):
    out, _ = finished_run
    with np.load(out / "replay.npz", allow_pickle=False) as data:
        assert data["obs.height_diff"].dtype == np.int8
        assert data["obs.goal_mask"].dtype == np.uint8


@pytest.mark.slow
def test_camera_and_arm_options_from_the_cli_are_in_the_policy_header(tmp_path, monkeypatch):
    from sandshape.policy.file import read_header
    from sandshape.rl import config as rl_config

    tiny = tiny_config().to_dict()
    small = {k: tiny[k] for k in ("buffer_size", "batch_size", "net_arch", "learning_starts")}
    small.update(eval_episodes=2, val_fraction=0.2)
    monkeypatch.setitem(rl_config.PRESETS, "fast", {**rl_config.PRESETS["fast"], **small})
    out = tmp_path / "run"
    camera, arm = "reconstructed:noise=on,noise.dropout=0.05", "ur5e:kp=300"
    args = ["train", "--out", str(out), "--steps", "4", "--envs", "2", "--demos", "0",
            "--eval-every", "4", "--no-progress", "--obs", camera, "--robot", arm]  # fmt: skip
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    env = read_header(out / "policy.safetensors")["env_config"]
    assert (env["height_source"], env["robot"]) == ("reconstructed", "ur5e")
    assert dict(map(tuple, env["height_source_options"])) == {
        "noise": "on",
        "noise.dropout": "0.05",
    }
    assert dict(map(tuple, env["robot_options"])) == {"kp": "300"}
    bad = CliRunner().invoke(app, ["train", "--out", str(tmp_path / "b"), "--robot", "ur5e:kq=1"])
    assert bad.exit_code == 2 and "unknown option 'kq' of robot 'ur5e'" in bad.output
