"""The torch side of policy files: build an actor from its spec, write one, rebuild the torch
actor of a loaded file, snapshot a training network for the NumPy strategy, and import SB3
``.zip`` files.

Reading a file and acting with it needs none of this (:mod:`sandshape.policy`); training does.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from sandshape.atomic import write_bytes_atomic
from sandshape.env.config import EnvConfig
from sandshape.env.observations import action_space, observation_space
from sandshape.errors import ConfigError, PolicyFileError
from sandshape.policy.algos import algorithm
from sandshape.policy.file import FORMAT, META_KEY, LoadedPolicy, PolicySpec
from sandshape.rl.encoders import MapEncoder
from sandshape.rl.heads import BinnedPolicy


def policy_class(algo: str):
    """The SB3 policy class of ``algo``."""
    return algorithm(algo).policy_class()


def build_actor(spec: PolicySpec) -> nn.Module:
    """A fresh actor of ``spec`` (random weights), in eval mode: SB3's actor of its algorithm,
    or a :class:`~sandshape.rl.heads.BinnedPolicy` when it has a binned head."""
    from sandshape.rl.encoders import policy_kwargs

    if spec.head is not None:
        space = observation_space(spec.env_config)
        return BinnedPolicy(space, spec.encoder, spec.net_arch, spec.head).eval()
    kwargs = policy_kwargs(spec.encoder, spec.algo, spec.net_arch)
    policy = policy_class(spec.algo)(
        observation_space(spec.env_config), action_space(), lambda _: 0.0, **kwargs
    )
    return policy.actor.eval()


def save_policy(
    path: str | Path, actor: nn.Module, spec: PolicySpec, provenance: dict[str, Any]
) -> Path:
    """Write ``actor``'s weights and the header atomically (temporary file + rename).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    from safetensors.torch import save

    tensors = {k: v.detach().cpu().contiguous().clone() for k, v in actor.state_dict().items()}
    header = {"format": FORMAT, "version": spec.version, **spec.to_dict(), "provenance": provenance}
    metadata = {META_KEY: json.dumps(header, sort_keys=True)}
    return write_bytes_atomic(path, save(tensors, metadata=metadata))


def torch_actor(policy: LoadedPolicy) -> nn.Module:
    """The torch actor of a loaded policy file (its checked weights copied in), in eval mode."""
    actor = build_actor(policy.spec)
    actor.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in policy.weights.items()})
    return actor.eval()


def snapshot(actor: nn.Module, spec: PolicySpec, path: str | Path = "training") -> LoadedPolicy:
    """A :class:`~sandshape.policy.file.LoadedPolicy` of ``actor``'s weights now (copies), so
    that the NumPy strategy can drive the network that training refits in place."""
    weights = {k: v.detach().cpu().numpy().copy() for k, v in actor.state_dict().items()}
    return LoadedPolicy(spec, {}, Path(path), weights)


def actor_actions(
    actor: nn.Module, algo: str, obs: dict[str, np.ndarray], deterministic: bool = True
) -> np.ndarray:
    """Actions ``(B, 3)`` in [-1, 1] for a batched observation, one forward pass (a binned
    policy's most probable bins; its stop is the strategy's business, see
    :class:`~sandshape.policy.strategy.StopRule`)."""
    if isinstance(actor, BinnedPolicy):
        return actor.decide(obs)[0]
    tensors = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in obs.items()}
    with torch.no_grad():
        if algorithm(algo).stochastic:
            actions = actor(tensors, deterministic=deterministic)
        else:
            actions = actor(tensors)
    return actions.numpy().astype(np.float64)


def import_sb3_zip(
    zip_path: str | Path, out: str | Path, algo: str, trust: bool, provenance: dict[str, Any]
) -> Path:
    """Convert a Stable-Baselines3 ``.zip`` (trained with :class:`MapEncoder`) to a policy file.

    SB3 archives contain pickled Python objects, which can run arbitrary code when loaded, so
    this refuses unless ``trust`` is True.
    """
    if not trust:
        raise ConfigError(
            "an SB3 .zip unpickles Python objects on load, which can run arbitrary code; pass "
            "--trust only for a file from a source you trust"
        )
    model_class = algorithm(algo).model_class()
    try:
        model = model_class.load(str(zip_path), device="cpu")
    except Exception as err:
        raise PolicyFileError(f"{zip_path} is not a loadable SB3 {algo} model ({err})") from None
    extractor = model.actor.features_extractor
    if not isinstance(extractor, MapEncoder):
        raise PolicyFileError(f"{zip_path} does not use sandshape's MapEncoder")
    net_arch = tuple(model.policy.net_arch if isinstance(model.policy.net_arch, list) else [])
    env_config = getattr(model, "sandshape_env_config", None) or EnvConfig()
    spec = PolicySpec(algo, extractor.spec, net_arch, env_config)
    return save_policy(out, model.actor, spec, {**provenance, "imported_from": str(zip_path)})
