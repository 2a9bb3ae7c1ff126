"""One trial of a study, as a Ray Tune function trainable.

A trial trains with :class:`sandshape.rl.train.Trainer` (the machinery of ``sandshape train``)
in its own run folder, reports every validation to Tune with a checkpoint (the policy of that
moment and the run's counters), then evaluates its final policy on the study's paired test
episodes and writes their per-episode values to the run folder (:func:`result_file`).

Resuming: the run folder (``config.json``, ``checkpoint.pt``, ``replay.npz``) holds the whole
training state; a trial that Tune restarts continues from it with what is left of its budget,
and a trial whose test values exist (:func:`result_file`) only reports them again. The test
values record the Ray node that evaluated them (:func:`this_node`).
"""

from __future__ import annotations

import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from sandshape.atomic import write_text_atomic
from sandshape.episodes.metrics import PAPER_METRICS


def result_file(episodes: int, seed: int) -> str:
    """Name of the per-episode test values of a trial's final policy in its run folder, for
    ``episodes`` paired test episodes of ``seed`` (a study with other test episodes
    evaluates the same trained policy again)."""
    return f"test_episodes_{int(episodes)}_seed{int(seed)}.json"


#: Files of the run folder copied into each Tune checkpoint.
CHECKPOINT_FILES = ("policy.safetensors", "checkpoint.json", "config.json")


def trial_params(trial, budget, run_dir: Path, test_episodes: int, eval_seed: int) -> dict:
    """The plain (JSON-ready) parameters of one trial, as Tune's ``param_space`` holds them."""
    from sandshape.reproduce.study import trial_config

    return {
        "trial_id": trial.trial_id,
        "study_variant": trial.variant.name,
        "seed": trial.seed,
        "train_config": trial_config(trial, budget).to_dict(),
        "minutes": budget.minutes,
        "run_dir": str(run_dir),
        "test_episodes": test_episodes,
        "eval_seed": eval_seed,
    }


def _report(metrics: dict[str, Any], run_dir: Path | None = None) -> None:
    """``tune.report`` with, when ``run_dir`` is given, a checkpoint of its policy files."""
    from ray import tune

    scalars = {k: v for k, v in metrics.items() if isinstance(v, (int, float, str, bool))}
    if run_dir is None:
        tune.report(scalars)
        return
    with tempfile.TemporaryDirectory() as folder:
        for name in CHECKPOINT_FILES:
            if (run_dir / name).is_file():
                shutil.copy2(run_dir / name, Path(folder) / name)
        tune.report(scalars, checkpoint=tune.Checkpoint.from_directory(folder))


def _trainer(params: dict, run_dir: Path):
    """A trainer resuming the run folder with what is left of the time budget, or a fresh one
    when the folder holds no run or one stopped during its warm start (demonstrations, cloning,
    critic warm-up), which cannot resume."""
    from sandshape.rl import checkpoint as ckpt
    from sandshape.rl.config import TrainConfig
    from sandshape.rl.train import CONFIG_FILE, Trainer

    config = TrainConfig.from_dict(params["train_config"])
    minutes = float(params["minutes"])
    hook = {"on_validation": lambda entry: _report(entry, run_dir)}
    if (run_dir / CONFIG_FILE).is_file() and (run_dir / ckpt.META_FILE).is_file():
        meta = ckpt.read_meta(run_dir)
        if not config.demos or meta.get("demonstrations"):  # past its warm start
            spent = float(meta.get("wall_time_s", 0.0)) / 60
            left = max(minutes - spent, 1e-3) if minutes > 0 else 0.0
            return Trainer.resume(
                run_dir, steps=config.steps, progress=False, max_minutes=left, **hook
            )
    if run_dir.exists():
        shutil.rmtree(run_dir)
    return Trainer(config, run_dir, progress=False, max_minutes=minutes, **hook)


def run_trial(params: dict) -> None:
    """The Tune trainable: train, report, evaluate the final policy on the test episodes."""
    import numba
    import torch

    numba.set_num_threads(1)
    torch.set_num_threads(1)
    run_dir = Path(params["run_dir"])
    result_path = run_dir / result_file(params["test_episodes"], params["eval_seed"])
    if not result_path.is_file():
        from sandshape.rl.train import LAST_POLICY

        trained = (run_dir / LAST_POLICY).is_file() and any(run_dir.glob("test_episodes_*.json"))
        if not trained:  # a policy evaluated before has finished its training
            result = _trainer(params, run_dir).run()
            if result.interrupted:
                raise KeyboardInterrupt
        values = {**evaluate_policy(run_dir, params), "node": this_node()}
        write_text_atomic(result_path, json.dumps(values) + "\n")
    values = json.loads(result_path.read_text(encoding="utf-8"))
    summary = {f"test_{k}": float(np.mean(values["episodes"][k])) for k in PAPER_METRICS}
    node = values.get("node", {})
    _report({"done": True, **summary, "steps": values["steps"], "node_id": node.get("id", "")})


def this_node() -> dict[str, str]:
    """The Ray node this process runs on: its id and IP address (which node evaluated a
    trial's final policy; several nodes of one machine share an address)."""
    import ray

    return {"id": ray.get_runtime_context().get_node_id(), "ip": ray.util.get_node_ip_address()}


def evaluate_policy(run_dir: Path, params: dict) -> dict[str, Any]:
    """Per-episode test metrics of the run's final policy (its own observation settings)."""
    from sandshape.env.sand_env import load_default_goals
    from sandshape.evaluate import EvalConfig, evaluate
    from sandshape.goals import sand_config_for
    from sandshape.rl import checkpoint as ckpt
    from sandshape.rl.config import TrainConfig
    from sandshape.rl.train import LAST_POLICY

    goals = load_default_goals("test")
    config = TrainConfig.from_dict(params["train_config"])
    env = replace(config.env_config(), sand=sand_config_for(goals))
    spec = f"rl:{run_dir / LAST_POLICY}"
    evaluation = evaluate(
        [spec],
        goals,
        EvalConfig(episodes=int(params["test_episodes"]), seed=int(params["eval_seed"])),
        env,
    )
    values = evaluation.results[evaluation.methods[0]].values
    meta = ckpt.read_meta(run_dir)
    return {
        "trial_id": params["trial_id"],
        "steps": int(meta["num_timesteps"]),
        "updates": int(meta["n_updates"]),
        "wall_time_s": float(meta.get("wall_time_s", 0.0)),
        "history": meta.get("history", []),
        "episodes": {k: v.tolist() for k, v in values.items() if k != "runtime_s"},
    }
