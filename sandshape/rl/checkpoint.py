"""Resumable training state: network and optimiser tensors, counters, and the replay buffer.

Tensors go through ``torch.save`` and come back with ``torch.load(weights_only=True)``, which
only rebuilds tensors and plain containers (no arbitrary unpickling); the replay buffer is a
plain ``.npz`` read with ``allow_pickle=False``. Every file is written to a temporary file in
the same folder and renamed into place, so an interrupted save never leaves a broken checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from sandshape.atomic import atomic_write, write_text_atomic
from sandshape.rl.errors import PolicyFileError

STATE_FILE = "checkpoint.pt"
BUFFER_FILE = "replay.npz"
META_FILE = "checkpoint.json"


def _optimizers(model) -> dict[str, torch.optim.Optimizer]:
    optimizers = {"actor": model.actor.optimizer, "critic": model.critic.optimizer}
    if getattr(model, "ent_coef_optimizer", None) is not None:
        optimizers["ent_coef"] = model.ent_coef_optimizer
    return optimizers


def save_checkpoint(model, out: Path, meta: dict[str, Any], buffer: bool = True) -> None:
    """Write the model's training state (and the replay buffer) under ``out``."""
    state = {
        "policy": model.policy.state_dict(),
        "optimizers": {k: opt.state_dict() for k, opt in _optimizers(model).items()},
    }
    if getattr(model, "log_ent_coef", None) is not None:
        state["log_ent_coef"] = model.log_ent_coef.detach().clone()
    with atomic_write(out / STATE_FILE) as handle:
        torch.save(state, handle)
    if buffer:
        rb = model.replay_buffer
        rows = rb.buffer_size if rb.full else rb.pos  # only the rows written so far
        arrays = {f"obs.{k}": v[:rows] for k, v in rb.observations.items()}
        arrays |= {f"next_obs.{k}": v[:rows] for k, v in rb.next_observations.items()}
        arrays |= {"actions": rb.actions[:rows], "rewards": rb.rewards[:rows]}
        arrays |= {"dones": rb.dones[:rows], "timeouts": rb.timeouts[:rows]}
        arrays |= {"labels": rb.labels[: rb.demo_rows]}
        arrays["counters"] = np.array([rb.pos, int(rb.full), rb.demo_rows], dtype=np.int64)
        with atomic_write(out / BUFFER_FILE) as handle:
            np.savez(handle, **arrays)
    meta = {**meta, "num_timesteps": int(model.num_timesteps), "n_updates": int(model._n_updates)}
    write_text_atomic(out / META_FILE, json.dumps(meta, indent=1))


def read_meta(out: Path) -> dict[str, Any]:
    """The JSON part of a checkpoint; PolicyFileError when there is none."""
    path = out / META_FILE
    if not path.is_file():
        raise PolicyFileError(f"{out} holds no checkpoint to resume ({META_FILE} is missing)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        raise PolicyFileError(f"{path} is corrupt (invalid JSON)") from None


def load_checkpoint(model, out: Path) -> dict[str, Any]:
    """Restore what :func:`save_checkpoint` wrote into a freshly built ``model``."""
    meta = read_meta(out)
    try:
        state = torch.load(out / STATE_FILE, weights_only=True)
        model.policy.load_state_dict(state["policy"])
        for key, opt in _optimizers(model).items():
            opt.load_state_dict(state["optimizers"][key])
        if "log_ent_coef" in state:
            with torch.no_grad():
                model.log_ent_coef.copy_(state["log_ent_coef"])
    except (OSError, RuntimeError, KeyError, ValueError) as err:
        raise PolicyFileError(f"the checkpoint in {out} cannot be restored ({err})") from None
    buffer_path = out / BUFFER_FILE
    if buffer_path.is_file():
        rb = model.replay_buffer
        with np.load(buffer_path, allow_pickle=False) as data:
            rows = len(data["actions"])
            if rows > rb.buffer_size or data["actions"].shape[1:] != rb.actions.shape[1:]:
                raise PolicyFileError(f"the replay buffer in {out} does not fit this run")
            for key in rb.observations:
                rb.observations[key][:rows] = data[f"obs.{key}"]
                rb.next_observations[key][:rows] = data[f"next_obs.{key}"]
            for key in ("actions", "rewards", "dones", "timeouts"):
                getattr(rb, key)[:rows] = data[key]
            rb.labels[: len(data["labels"])] = data["labels"]
            rb.pos, full, rb.demo_rows = (int(v) for v in data["counters"])
            rb.full = bool(full)
    model.num_timesteps = int(meta["num_timesteps"])
    model._n_updates = int(meta["n_updates"])
    return meta
