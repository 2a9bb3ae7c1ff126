"""Policy files: the actor's weights in safetensors, everything needed to rebuild it in JSON.

A policy file is one ``.safetensors`` file. Its metadata entry ``"sandshape"`` holds a JSON
header: the algorithm, the encoder and network spec, the observation settings, the full
``EnvConfig`` the policy was trained in, and provenance (steps, wall time, seed, git revision,
command, validation metrics). Loading reads the header and the weights as NumPy arrays
(``safetensors.numpy``), checks every weight against the network the header describes, and
builds that network in NumPy (:class:`~sandshape.policy.network.NumpyActor`): nothing is
unpickled and nothing needs torch. Training writes these files (and rebuilds the torch actor
from one) in :mod:`sandshape.rl.actor`.
"""

from __future__ import annotations

import functools
import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces

from sandshape.env.config import EnvConfig
from sandshape.env.observations import observation_space
from sandshape.errors import ConfigError, PolicyFileError
from sandshape.policy.algos import ALGORITHMS, algorithm
from sandshape.policy.network import NumpyActor, expected_shapes
from sandshape.policy.residual import ResidualSpec
from sandshape.policy.serialize import env_config_from_dict, env_config_to_dict
from sandshape.policy.spec import MAX_LAYER_WIDTH, MAX_LAYERS, EncoderSpec, HeadSpec

#: Bounds of a policy header, which comes from a file: JSON size and nesting, hidden layers,
#: and the grid of its environment (the goal-cell limit).
MAX_HEADER_CHARS = 1_000_000
MAX_HEADER_DEPTH = 16
MAX_POLICY_CELLS = 256 * 256
MAX_ACTOR_WEIGHTS = 20_000_000

FORMAT = "sandshape-policy"
VERSION = 2
"""Format version written for a policy with a binned head; one without is written as 1."""
RESIDUAL_VERSION = 3
"""Format version of a residual policy (an SB3 actor whose action is a correction added to a
base planner's): a reader that predates it refuses the file instead of running the correction
as if it were the action."""
READ_VERSIONS = (1, 2, 3)
META_KEY = "sandshape"
CLONED_ALGO = "dagger"
"""``algo`` of a policy with a binned head (:mod:`sandshape.rl.heads`), trained by
``sandshape train --recipe dagger``."""
DTYPE = np.dtype(np.float32)
"""The one dtype of a policy's weights."""


@dataclass(frozen=True)
class PolicySpec:
    """What rebuilds an actor: algorithm, encoder, heads and the environment's settings.

    ``head`` is None for an SB3 actor (TD3, TQC, SAC) and a :class:`HeadSpec` for a binned
    policy with a stop (``algo`` "dagger"). ``residual`` is None for a policy whose action is
    executed as it is, and a :class:`~sandshape.policy.residual.ResidualSpec` for an SB3 actor
    whose action corrects a base planner's (the residual recipe).
    """

    algo: str
    encoder: EncoderSpec
    net_arch: tuple[int, ...]
    env_config: EnvConfig
    head: HeadSpec | None = None
    residual: ResidualSpec | None = None

    @property
    def version(self) -> int:
        """The format version a file of this spec is written with."""
        if self.residual is not None:
            return RESIDUAL_VERSION
        return VERSION if self.head is not None else 1

    def to_dict(self) -> dict[str, Any]:
        rows, cols = self.env_config.sand.grid_shape
        head = {} if self.head is None else {"head": self.head.to_dict()}
        if self.residual is not None:
            head["residual"] = self.residual.to_dict()
        return {
            **head,
            "algo": self.algo,
            "encoder": {
                k: list(v) if isinstance(v, tuple) else v for k, v in self.encoder.__dict__.items()
            },
            "net_arch": list(self.net_arch),
            "observation": {
                "keys": sorted(observation_space(self.env_config).spaces),
                "grid": [rows, cols],
                "height_diff_scale_mm": self.env_config.height_diff_scale_mm,
                # a registered source name (older configs held an enum of it)
                "height_source": str(
                    getattr(self.env_config.height_source, "value", self.env_config.height_source)
                ),
            },
            "env_config": env_config_to_dict(self.env_config),
        }

    @classmethod
    def from_dict(cls, header: dict[str, Any]) -> PolicySpec:
        try:
            algo = header["algo"]
            head = HeadSpec(**header["head"]) if "head" in header else None
            residual = ResidualSpec(**header["residual"]) if "residual" in header else None
            if algo not in ALGORITHMS and not (algo == CLONED_ALGO and head is not None):
                raise ConfigError(f"unknown algorithm {algo!r}")
            encoder = EncoderSpec(**header["encoder"])
            net_arch = header["net_arch"]
            if (
                not isinstance(net_arch, list)
                or not 1 <= len(net_arch) <= MAX_LAYERS
                or not all(type(w) is int and 1 <= w <= MAX_LAYER_WIDTH for w in net_arch)
            ):
                raise ConfigError(
                    f"net_arch must be 1 to {MAX_LAYERS} integer widths in [1, "
                    f"{MAX_LAYER_WIDTH}], got {str(net_arch)[:80]}"
                )
            env_config = env_config_from_dict(header["env_config"])
            rows, cols = env_config.sand.grid_shape
            if rows * cols > MAX_POLICY_CELLS:
                raise ConfigError(
                    f"env_config grid {rows} x {cols} is above the limit of {MAX_POLICY_CELLS} "
                    "cells"
                )
            outputs = head.outputs if head is not None else 6
            _check_network_size(encoder, tuple(net_arch), (rows, cols), outputs)
            spec = cls(algo, encoder, tuple(net_arch), env_config, head, residual)
            _check_agreement(header, spec)
        except (KeyError, TypeError, ValueError, OverflowError) as err:
            detail = str(err).splitlines()[0][:200] if str(err) else type(err).__name__
            raise PolicyFileError(f"its header does not describe a policy ({detail})") from None
        return spec


def _check_agreement(header: dict[str, Any], spec: PolicySpec) -> None:
    """ConfigError where the header states one fact twice and the two disagree.

    The ``observation`` block and the format version are written from the spec itself (the
    environment's observation space; version 2 exactly when there is a binned head, whose
    ``algo`` is "dagger"), so a header whose copies differ was edited or assembled by hand, and
    which of them the network was trained with cannot be told.
    """
    binned = spec.head is not None
    if binned != (spec.algo == CLONED_ALGO):
        raise ConfigError(
            f"algo {spec.algo!r} {'with' if binned else 'without'} a binned head (a binned head "
            f"belongs to algo {CLONED_ALGO!r} only)"
        )
    if binned and spec.residual is not None:
        raise ConfigError("a binned policy cannot be a residual (its stop is its own)")
    version = spec.version
    if header.get("version") != version:
        kind = "binned" if binned else ("residual" if spec.residual is not None else "SB3")
        raise ConfigError(
            f"version {header.get('version')} contradicts its {kind} actor, which is version "
            f"{version}"
        )
    stated, derived = header.get("observation"), spec.to_dict()["observation"]
    if not isinstance(stated, dict) or set(stated) != set(derived):
        raise ConfigError(f"its observation must be a mapping of {', '.join(sorted(derived))}")
    fields = sorted(k for k in derived if stated[k] != derived[k])
    if fields:
        given = "; ".join(f"{k} {derived[k]}" for k in fields)
        verb = "disagrees" if len(fields) == 1 else "disagree"
        raise ConfigError(f"its observation {', '.join(fields)} {verb} with its env_config "
                          f"(which gives {given})"[:200])  # fmt: skip


def _check_network_size(
    encoder: EncoderSpec, net_arch: tuple[int, ...], grid, outputs: int = 6
) -> None:
    """Count the actor's weights from the sizes alone, before any is allocated: a header can
    describe a network of terabytes, or convolutions that do not fit the grid."""
    h, w = grid
    convs, channels = 0, 3
    layers = zip(
        encoder.channels, encoder.kernels, encoder.strides, encoder.layer_paddings, strict=True
    )
    for out, kernel, stride, pad in layers:
        h, w = (h + 2 * pad - kernel) // stride + 1, (w + 2 * pad - kernel) // stride + 1
        if h < 1 or w < 1:
            raise ConfigError(
                f"encoder kernel {kernel} with stride {stride} leaves no output on the "
                f"{grid[0]} x {grid[1]} grid"
            )
        convs += channels * out * kernel * kernel
        channels = out
    branches = 2 if encoder.kind == "gated" else 1
    size = branches * (convs + channels * h * w * encoder.map_features)
    size += 9 * encoder.ee_features + encoder.ee_features**2
    size += (encoder.map_features + encoder.ee_features) * encoder.features_dim
    widths = (encoder.features_dim, *net_arch, outputs)
    size += sum(a * b for a, b in zip(widths[:-1], widths[1:], strict=True))
    if size > MAX_ACTOR_WEIGHTS:
        raise ConfigError(
            f"the network it describes has about {size} weights, above the limit of "
            f"{MAX_ACTOR_WEIGHTS}"
        )


@dataclass
class LoadedPolicy:
    """A policy read from a file: its spec, header and weights, and its network in NumPy.

    Attributes
    ----------
    spec : PolicySpec
        What the network is.
    header : dict
        The file's JSON header (provenance included).
    path : pathlib.Path
        Where it was read from.
    weights : dict of str to numpy.ndarray
        The actor's float32 weights, named as torch's ``state_dict`` names them.
    """

    spec: PolicySpec
    header: dict[str, Any]
    path: Path
    weights: dict[str, np.ndarray] = field(repr=False)

    @property
    def observation_space(self) -> spaces.Dict:
        return observation_space(self.spec.env_config)

    @functools.cached_property
    def network(self) -> NumpyActor:
        """The actor in NumPy (built once)."""
        spec = self.spec
        stochastic = spec.head is None and algorithm(spec.algo).stochastic
        return NumpyActor(spec.encoder, spec.net_arch, spec.head, stochastic,
                          _map_shapes(spec.env_config), self.weights)  # fmt: skip


def _map_shapes(env: EnvConfig) -> dict[str, tuple[int, ...]]:
    return {k: tuple(v.shape or ()) for k, v in observation_space(env).spaces.items()}


def network_shapes(spec: PolicySpec) -> dict[str, tuple[int, ...]]:
    """Name -> shape of every weight of the actor ``spec`` describes."""
    stochastic = spec.head is None and algorithm(spec.algo).stochastic
    return expected_shapes(spec.encoder, spec.net_arch, spec.head, stochastic,
                           _map_shapes(spec.env_config))  # fmt: skip


def check_weights(weights: dict[str, np.ndarray], spec: PolicySpec, path: Path | str) -> None:
    """PolicyFileError unless ``weights`` are exactly the finite float32 arrays of the network
    ``spec`` describes (names, shapes, dtype)."""
    expected = network_shapes(spec)
    missing = sorted(set(expected) - set(weights))
    extra = sorted(set(weights) - set(expected))
    shapes = [k for k in expected if k in weights and tuple(weights[k].shape) != expected[k]]
    dtypes = [k for k in expected if k in weights and weights[k].dtype != DTYPE]
    if dtypes and not (missing or extra or shapes):
        key = dtypes[0]
        raise PolicyFileError(
            f"{path}: tensor {key!r} is {weights[key].dtype}, the network needs {DTYPE}"
        )
    if missing or extra or shapes:
        detail = (missing and f"missing {missing[:3]}") or (extra and f"unexpected {extra[:3]}")
        detail = detail or f"shape of {shapes[:3]}"
        raise PolicyFileError(
            f"{path}: the weights do not match the network in its header ({detail})"
        )
    if not all(np.isfinite(w).all() for w in weights.values()):
        raise PolicyFileError(f"{path} has non-finite weights")


def read_header(path: str | Path) -> dict[str, Any]:
    """The JSON header of a policy file; raises PolicyFileError on anything else."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy file {path} does not exist")
    if path.suffix == ".zip":
        raise PolicyFileError(
            f"{path} is a Stable-Baselines3 .zip, which unpickles code on load; convert it with "
            "'sandshape train --import-sb3 FILE --trust --out DIR' if you trust its source"
        )
    try:
        with safe_open(str(path), framework="numpy") as handle:
            metadata = handle.metadata() or {}
    except Exception as err:  # safetensors raises its own error types and OSError
        raise PolicyFileError(
            f"{path} is not a readable policy file (corrupt, truncated or not safetensors: "
            f"{str(err).splitlines()[0] if str(err) else type(err).__name__})"
        ) from None
    if META_KEY not in metadata:
        raise PolicyFileError(f"{path} is a safetensors file but not a sandshape policy")
    text = metadata[META_KEY]
    if len(text) > MAX_HEADER_CHARS:
        raise PolicyFileError(
            f"{path}: the policy header has {len(text)} characters, above the limit of "
            f"{MAX_HEADER_CHARS}"
        )
    try:
        header = json.loads(text, object_pairs_hook=_unique_keys)
    except _DuplicateKeyError as err:
        raise PolicyFileError(f"{path}: the policy header names {err} twice") from None
    except json.JSONDecodeError:
        raise PolicyFileError(f"{path} has a corrupt policy header (invalid JSON)") from None
    except RecursionError:
        raise PolicyFileError(f"{path}: the policy header is nested too deeply") from None
    if _depth(header) > MAX_HEADER_DEPTH:
        raise PolicyFileError(
            f"{path}: the policy header is nested deeper than {MAX_HEADER_DEPTH} levels"
        )
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is a safetensors file but not a sandshape policy")
    if header.get("version") not in READ_VERSIONS:
        raise PolicyFileError(
            f"{path} is policy format version {header.get('version')}, this sandshape reads "
            f"versions {', '.join(map(str, READ_VERSIONS))}"
        )
    return header


class _DuplicateKeyError(ValueError):
    """A JSON object with a key twice (``json`` would keep the last silently)."""


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    mapping = dict(pairs)
    if len(mapping) != len(pairs):
        counts = Counter(k for k, _ in pairs)
        twice = next(k for k, _ in pairs if counts[k] > 1)
        raise _DuplicateKeyError(repr(twice)[:80])
    return mapping


def _depth(value: Any, level: int = 0) -> int:
    """Nesting depth of decoded JSON (stops counting past the limit)."""
    if level > MAX_HEADER_DEPTH or not isinstance(value, (dict, list)):
        return level
    items = value.values() if isinstance(value, dict) else value
    return max((_depth(item, level + 1) for item in items), default=level + 1)


def load_policy(path: str | Path) -> LoadedPolicy:
    """Read a policy file without unpickling anything and without torch.

    Raises
    ------
    PolicyFileError
        If the file is missing, corrupt, truncated, foreign, or its weights do not match the
        network its header describes.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(path)
    header = read_header(path)
    try:
        spec = PolicySpec.from_dict(header)
    except PolicyFileError as err:
        raise PolicyFileError(f"{path}: {err}") from None
    try:
        weights = load_file(str(path))
    except (SafetensorError, OSError, ValueError, TypeError) as err:
        raise PolicyFileError(f"{path} has corrupt weights ({err})") from None
    check_weights(weights, spec, path)
    return LoadedPolicy(spec, header, path, weights)
