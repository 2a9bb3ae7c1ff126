"""Depth-camera noise, reproducible per episode and independent of batching.

Each box carries a 64-bit seed (drawn from its episode's generator at reset) and a frame
counter; every pixel's draws are a counter-based hash of (seed, frame, pixel), so a box's noise
is the same whether it runs alone or in a batch of 64, and needs no Python loop over boxes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sandshape.perception import kernels
from sandshape.perception.config import NoiseConfig


def episode_seeds(rngs: Sequence[np.random.Generator]) -> np.ndarray:
    """One uint64 noise seed per generator (one draw from each)."""
    return np.array(
        [rng.integers(0, 2**63, dtype=np.int64) for rng in rngs], dtype=np.int64
    ).astype(np.uint64)


def apply_depth_noise(
    depth: np.ndarray, noise: NoiseConfig, seeds: np.ndarray, frames: np.ndarray
) -> np.ndarray:
    """A noisy copy of depth images ``(B, h, w)`` [m] (NaN = no return).

    Parameters
    ----------
    depth : numpy.ndarray
        Clean depth images, float32.
    noise : NoiseConfig
        Flying pixels at depth edges, depth noise ``~ depth**2``, dropout (in that order).
    seeds, frames : numpy.ndarray
        ``(B,)`` uint64 per-box seed and frame number.
    """
    batch, rows, cols = depth.shape
    clean = np.ascontiguousarray(depth.reshape(batch, -1), dtype=np.float32)
    out = np.empty_like(clean)
    kernels.depth_noise(
        clean, out, np.asarray(seeds, dtype=np.uint64), np.asarray(frames, dtype=np.uint64),
        cols, float(noise.depth_sigma_coeff), float(noise.dropout), float(noise.flying_prob),
        float(noise.edge_jump),
    )  # fmt: skip
    return out.reshape(batch, rows, cols)
