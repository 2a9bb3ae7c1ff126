"""Random tool trajectories for exercising the simulator (property tests, benchmarks)."""

from __future__ import annotations

import numpy as np

from sandshape.sim.config import SandConfig


def random_tool_walk(
    rng: np.random.Generator,
    batch: int,
    steps: int,
    config: SandConfig,
    max_increment: float = 0.04,
    margin: float = 0.0,
    z_min: float = 0.0,
    z_max: float | None = None,
) -> np.ndarray:
    """``(steps, batch, 3)`` tool positions [m] of a uniform random walk per box.

    Each walk starts 2 cm above the flat bed over the central 60 % of the box, then moves by
    uniform increments of up to ``max_increment`` per axis, clipped like an environment would.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of every draw.
    batch, steps : int
        Number of boxes and of positions per walk.
    config : SandConfig
        The box.
    max_increment : float
        Largest move per axis and step [m].
    margin : float
        How far x and y may leave the box [m] (0 keeps the tool centre inside).
    z_min, z_max : float
        Range of the tool bottom [m]; ``z_max`` defaults to ``h0 + 0.07``.
    """
    width, depth = config.box_size
    z_max = config.h0 + 0.07 if z_max is None else z_max
    pos = np.column_stack(
        [
            rng.uniform(0.2 * width, 0.8 * width, batch),
            rng.uniform(0.2 * depth, 0.8 * depth, batch),
            np.full(batch, config.h0 + 0.02),
        ]
    )
    low = np.array([-margin, -margin, z_min])
    high = np.array([width + margin, depth + margin, z_max])
    walk = np.empty((steps, batch, 3))
    for k in range(steps):
        walk[k] = pos
        pos = np.clip(pos + rng.uniform(-max_increment, max_increment, (batch, 3)), low, high)
    return walk
