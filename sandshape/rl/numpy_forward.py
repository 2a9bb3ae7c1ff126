"""A binned policy's forward pass in NumPy, for one robot's small batches.

For one observation, the torch network's forward pass is some 40 tensor operations whose
arithmetic is tiny (about two million multiply-adds) and whose dispatch is not: each one runs
through a large stack of code that, on a real robot's loop, has been pushed out of the caches by
the simulator or the planner since the last decision. Measured cold (after other work), a
decision through the traced and frozen TorchScript graph takes about 1.2 ms, even with the
weights in cache; NumPy's dozen calls on the same arithmetic take about 0.8 ms (0.6 and 0.36 ms
in a tight loop). The network here is the same
one, read from the module's weights: convolutions are one gather (im2col, indices built once)
and one matrix product each, activations stay channels-last so no layer transposes, and the
result equals the torch pass to float32 rounding (about 1e-5 on the logits), the same order of
difference as between two torch batch sizes.

Training, large batches and gradients stay in torch; :meth:`BinnedPolicy.decide
<sandshape.rl.heads.BinnedPolicy.decide>` uses this for batches of at most
:data:`~sandshape.rl.heads.SERIAL_BATCH`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from torch import nn

from sandshape.rl.encoders import BRANCH_KEYS, EGO_CHANNELS, VECTOR_KEYS

Array = np.ndarray
Layer = Callable[[Array], Array]


def _weights(module: nn.Module) -> tuple[Array, Array]:
    return (
        module.weight.detach().cpu().numpy().astype(np.float32),
        module.bias.detach().cpu().numpy().astype(np.float32),
    )


class Conv2d:
    """A ``Conv2d`` + ReLU on ``(B, C, H, W)`` (``channels_last=False``) or ``(B, H, W, C)``
    input; output ``(B, H_out, W_out, C_out)`` channels-last.

    Parameters
    ----------
    conv : torch.nn.Conv2d
        The layer (no dilation, no groups).
    shape : tuple of int
        ``(C, H, W)`` of its input.
    channels_last : bool
        Layout of the input.
    """

    def __init__(self, conv: nn.Conv2d, shape: tuple[int, int, int], channels_last: bool):
        if conv.groups != 1 or conv.dilation != (1, 1) or conv.padding_mode != "zeros":
            raise NotImplementedError("only plain zero-padded convolutions")
        weight, self.bias = _weights(conv)
        channels, rows, cols = shape
        (k_r, k_c), (s_r, s_c), (p_r, p_c) = conv.kernel_size, conv.stride, conv.padding
        self.padding = (p_r, p_c)
        self.channels_last = channels_last
        padded_r, padded_c = rows + 2 * p_r, cols + 2 * p_c
        self.out_rows, self.out_cols = (padded_r - k_r) // s_r + 1, (padded_c - k_c) // s_c + 1
        if channels_last:
            strides = (1, padded_c * channels, channels)  # element strides of (c, r, col)
        else:
            strides = (padded_r * padded_c, padded_c, 1)
        c, i, j = np.meshgrid(
            np.arange(channels), np.arange(k_r), np.arange(k_c), indexing="ij"
        )  # the order of torch's weight (out, c, i, j)
        tap = (c * strides[0] + i * strides[1] + j * strides[2]).reshape(-1)
        out_r, out_c = np.meshgrid(
            np.arange(self.out_rows) * s_r, np.arange(self.out_cols) * s_c, indexing="ij"
        )
        corner = (out_r * strides[1] + out_c * strides[2]).reshape(-1)
        self.index = corner[:, None] + tap[None, :]  # (positions, C * k_r * k_c)
        self.weight = np.ascontiguousarray(weight.reshape(len(weight), -1).T)
        self.out_shape = (len(weight), self.out_rows, self.out_cols)

    def __call__(self, x: Array) -> Array:
        p_r, p_c = self.padding
        if p_r or p_c:
            x = _pad(x, p_r, p_c, self.channels_last)
        # (np.take: the same gather as fancy indexing, in about 60 % of the time)
        columns = np.take(x.reshape(len(x), -1), self.index, axis=1)
        y = columns @ self.weight
        y += self.bias
        np.maximum(y, 0.0, out=y)
        return y.reshape(len(x), self.out_rows, self.out_cols, -1)


def _pad(x: Array, p_r: int, p_c: int, channels_last: bool) -> Array:
    """Zero padding by slice assignment (``np.pad`` costs ten times as much on small maps)."""
    if channels_last:
        batch, rows, cols, channels = x.shape
        padded = np.zeros((batch, rows + 2 * p_r, cols + 2 * p_c, channels), x.dtype)
        padded[:, p_r : p_r + rows, p_c : p_c + cols] = x
    else:
        batch, channels, rows, cols = x.shape
        padded = np.zeros((batch, channels, rows + 2 * p_r, cols + 2 * p_c), x.dtype)
        padded[:, :, p_r : p_r + rows, p_c : p_c + cols] = x
    return padded


class Linear:
    """A ``Linear`` layer, with the ReLU that follows it when ``relu``; ``flat_shape``: the
    ``(C, H, W)`` that a ``Flatten`` before it flattened, for channels-last input."""

    def __init__(self, linear: nn.Linear, relu: bool, flat_shape: tuple[int, ...] | None = None):
        weight, self.bias = _weights(linear)
        if flat_shape is not None:  # torch flattened (c, h, w); the input here is (h, w, c)
            weight = weight.reshape(len(weight), *flat_shape).transpose(0, 2, 3, 1)
        self.weight = np.ascontiguousarray(weight.reshape(len(weight), -1).T)
        self.relu = relu

    def __call__(self, x: Array) -> Array:
        y = x.reshape(len(x), -1) @ self.weight
        y += self.bias
        return np.maximum(y, 0.0, out=y) if self.relu else y


def sequential(module: nn.Sequential, shape: tuple[int, ...] | None = None) -> list[Layer]:
    """NumPy layers of a torch ``Sequential`` of Conv2d, Linear, ReLU and Flatten (nested
    ``Sequential`` too); ``shape``: ``(C, H, W)`` of a map input. A ReLU must follow each
    convolution."""
    modules = list(_flat(module))
    layers: list[Layer] = []
    channels_last = False
    for position, layer in enumerate(modules):
        relu = position + 1 < len(modules) and isinstance(modules[position + 1], nn.ReLU)
        if isinstance(layer, nn.Conv2d):
            if not relu or shape is None:
                raise NotImplementedError("a convolution must have a map input and a ReLU")
            conv = Conv2d(layer, shape, channels_last)
            layers.append(conv)
            shape, channels_last = conv.out_shape, True
        elif isinstance(layer, nn.Linear):
            layers.append(Linear(layer, relu, shape if channels_last else None))
            shape, channels_last = None, False
        elif not isinstance(layer, (nn.ReLU, nn.Flatten)):
            raise NotImplementedError(f"no NumPy layer for {type(layer).__name__}")
    return layers


def _flat(module: nn.Module):
    for child in module.children() if isinstance(module, nn.Sequential) else [module]:
        yield from _flat(child) if isinstance(child, nn.Sequential) else [child]


def run(layers: list[Layer], x: Array) -> Array:
    for layer in layers:
        x = layer(x)
    return x


def egocentric(obs: dict[str, Array], window: int) -> Array:
    """NumPy twin of :func:`sandshape.rl.encoders.egocentric` (the same windows exactly):
    ``(B, 3, window, window)`` of the height difference, goal mask and an inside-the-box mask,
    centred on the tool's cell (the rounded centroid of its mask, halves up; the box centre
    when the tool is outside); 0 beyond the box."""
    tool = obs["ee_mask"][:, 0]
    batch, rows, cols = tool.shape
    area = tool.sum(axis=(1, 2))
    outside = area == 0
    area = np.maximum(area, 1)
    centre_row = tool.sum(axis=2) @ np.arange(rows, dtype=tool.dtype) / area
    centre_col = tool.sum(axis=1) @ np.arange(cols, dtype=tool.dtype) / area
    centre_row = np.where(outside, (rows - 1) / 2, centre_row)
    centre_col = np.where(outside, (cols - 1) / 2, centre_col)
    half = window // 2
    width = cols + window
    channels = len(EGO_CHANNELS) + 1
    padded = np.zeros((batch, channels, rows + window, width), np.float32)
    for channel, key in enumerate(EGO_CHANNELS):
        padded[:, channel, half : half + rows, half : half + cols] = obs[key][:, 0]
    padded[:, -1, half : half + rows, half : half + cols] = 1.0
    # each window's top-left element in the flat padded batch, plus the taps of one window
    top = np.floor(centre_row + 0.5).astype(np.int64) * width
    top += np.floor(centre_col + 0.5).astype(np.int64)
    top += np.arange(batch) * padded[0].size
    taps = _window_taps(window, channels, rows, cols)
    return padded.reshape(-1)[top[:, None, None] + taps].reshape(batch, channels, window, window)


@functools.lru_cache(maxsize=16)
def _window_taps(window: int, channels: int, rows: int, cols: int) -> Array:
    """``(channels, window**2)`` flat offsets of a window's elements in one padded box."""
    width = cols + window
    offsets = (np.arange(window)[:, None] * width + np.arange(window)).reshape(-1)
    return np.arange(channels)[:, None] * ((rows + window) * width) + offsets[None, :]


def sigmoid(x: Array) -> Array:
    """The logistic function (float32 in, float32 out)."""
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class NumpyPolicy:
    """A :class:`~sandshape.rl.heads.BinnedPolicy`'s forward pass in NumPy (a snapshot of its
    weights): ``(logits (B, 3, bins), stop logit (B,))`` for a dict of float32 arrays.

    Raises NotImplementedError for a network it has no layer for (the caller falls back to
    torch).
    """

    def __init__(self, policy: nn.Module) -> None:
        encoder = policy.features_extractor
        self.spec = encoder.spec
        self.bins = policy.head_spec.bins
        branches = BRANCH_KEYS[self.spec.kind]
        size = {k: shape[-2:] for k, shape in encoder.observation_shapes.items()}
        self.branches = {
            name: sequential(getattr(encoder, name), (len(keys), *size[keys[0]]))
            for name, keys in branches.items()
        }
        window = self.spec.ego_window
        channels = len(EGO_CHANNELS) + 1  # and the inside-the-box mask
        self.ego = sequential(encoder.ego, (channels, window, window)) if window else None
        self.ee = sequential(encoder.ee)
        self.project = sequential(encoder.project)
        self.mlp = sequential(policy.mlp)

    def __call__(self, obs: dict[str, Array]) -> tuple[Array, Array]:
        obs = {k: np.asarray(v, dtype=np.float32) for k, v in obs.items()}
        vectors = [obs[k] for k in VECTOR_KEYS]
        if self.spec.velocity_gain > 0:
            velocity = obs["ee_pos"] - obs["ee_pos_prev"]
            vectors.append(np.float32(self.spec.velocity_gain) * velocity)
        features = [self._box_features(obs)]
        if self.ego is not None:
            features.append(run(self.ego, egocentric(obs, self.spec.ego_window)))
        features.append(run(self.ee, np.concatenate(vectors, axis=1)))
        out = run(self.mlp, run(self.project, np.concatenate(features, axis=1)))
        return out[:, : 3 * self.bins].reshape(-1, 3, self.bins), out[:, -1]

    def _box_features(self, obs: dict[str, Array]) -> Array:
        branches = BRANCH_KEYS[self.spec.kind]
        features = {
            name: run(layers, np.concatenate([obs[k] for k in branches[name]], axis=1))
            for name, layers in self.branches.items()
        }
        if self.spec.kind == "img":
            return np.concatenate([features["surface"], features["goal"]], axis=1)
        if self.spec.kind == "gated":
            return features["surface"] * sigmoid(features["goal"])
        return features["surface"]
