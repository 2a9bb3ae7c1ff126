"""Probe experiments on the simulator, for the tests and the benchmarks (not part of the
package): straight strokes and presses with their trench and pit measures, and random tool
walks that exercise every code path."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sandshape.sim import SandConfig, SandSim


@dataclass(frozen=True)
class Trench:
    """What a straight stroke left behind, after the tool was lifted out.

    Attributes
    ----------
    heights : (H, W) array
        Final heights [m].
    depth : float
        Centre-line depth [m]: mean depth below ``h0`` along the middle of the path (3 cm off
        either end), within a cell (or 2 mm, whichever is wider) of the centre line. On cells
        as wide as half the tool it is the mean over the path's width.
    mean_depth : float
        Mean depth [m] below ``h0`` over the tool's width along the middle of the path: the
        same region on every grid, so the measure to compare across cell sizes.
    berm : float
        Volume [m^3] above ``h0`` beyond the end of the path (more than 1 cm past the tool's
        last centre).
    removed : float
        Net displaced volume [m^3]: the volume missing below ``h0``.
    sub_heights : (H n, W n) array
        Final heights of the simulator's sub-cells [m] (``SandConfig.subdivision``; the cells
        themselves when it is 1): the model's own surface, of which ``heights`` is the mean.
    """

    heights: np.ndarray
    depth: float
    mean_depth: float
    berm: float
    removed: float
    sub_heights: np.ndarray


def box(cell: float, size: float = 0.48, **kwargs) -> SandConfig:
    """A square box ``size`` metres wide on cells of ``cell`` metres."""
    n = int(round(size / cell))
    return SandConfig(grid_shape=(n, n), cell_size=cell, **kwargs)


def stroke(
    config: SandConfig,
    depth: float,
    direction: tuple[float, float] = (1.0, 0.0),
    length: float = 0.16,
    step: float = 0.04,
    offset: tuple[float, float] = (0.0, 0.0),
) -> Trench:
    """Press ``depth`` into the bed, plough ``length`` along ``direction`` through the box centre
    (shifted by ``offset`` [m]) in moves of ``step``, lift out; measure the trench."""
    return strokes(config, depth, np.array([direction]), np.array([offset]), length, step)[0]


def strokes(
    config: SandConfig,
    depth: float,
    directions: np.ndarray,
    offsets: np.ndarray,
    length: float = 0.16,
    step: float = 0.04,
) -> list[Trench]:
    """``stroke`` for ``K`` directions ``(K, 2)`` and centre offsets ``(K, 2)`` [m] at once (one
    box each, one batched simulator)."""
    u = np.asarray(directions, dtype=float)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    centres = np.array(config.box_size)[None] / 2 + np.asarray(offsets, dtype=float)
    count = len(u)
    start = centres - u * length / 2
    z = config.h0 - depth

    def at(xy: np.ndarray, height: float) -> np.ndarray:
        return np.column_stack([xy, np.full(count, height)])

    sim = SandSim(config, count)
    sim.step(at(start, config.h0 + 0.02))
    sim.step(at(start, z))
    moves = int(round(length / step))
    for k in range(1, moves + 1):
        sim.step(at(start + u * length * k / moves, z))
    sim.step(at(start + u * length, config.h0 + 0.05))
    sub = sim.get_state().sub_heights
    return [
        trench_of(sim.heights[b].copy(), config, centres[b], u[b], length, sub[b])
        for b in range(count)
    ]


def trench_of(
    heights: np.ndarray,
    config: SandConfig,
    centre: np.ndarray,
    u: np.ndarray,
    length: float,
    sub_heights: np.ndarray | None = None,
) -> Trench:
    """The measures of the trench of a stroke of ``length`` along ``u`` centred at ``centre``
    on the cells of ``config`` (``sub_heights`` default: ``heights``)."""
    c = config.cell_size
    ys, xs = (np.indices(heights.shape) + 0.5) * c
    along = (xs - centre[0]) * u[0] + (ys - centre[1]) * u[1]
    across = -(xs - centre[0]) * u[1] + (ys - centre[1]) * u[0]
    middle = (np.abs(along) < length / 2 - 0.03) & (np.abs(across) <= max(c / 2, 0.002) + 1e-9)
    path = (np.abs(along) < length / 2 - 0.03) & (np.abs(across) < config.tool_size[1] / 2 - 1e-9)
    beyond = along > length / 2 + 0.01
    return Trench(
        heights=heights,
        depth=float(config.h0 - heights[middle].mean()),
        mean_depth=float(config.h0 - heights[path].mean()),
        berm=float(np.clip(heights - config.h0, 0, None)[beyond].sum() * c * c),
        removed=float(np.clip(config.h0 - heights, 0, None).sum() * c * c),
        sub_heights=heights if sub_heights is None else sub_heights,
    )


def presses(config: SandConfig, depths: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Press the tool ``depths`` (K,) [m] into the bed at the box centre shifted by ``offsets``
    (K, 2) [m] and lift it out; ``(2, K, H, W)`` heights while pressed and after lifting."""
    depths = np.asarray(depths, dtype=float)
    xy = np.array(config.box_size)[None] / 2 + np.asarray(offsets, dtype=float)
    sim = SandSim(config, len(depths))
    above = np.full(len(depths), config.h0 + 0.02)
    sim.step(np.column_stack([xy, above]))
    sim.step(np.column_stack([xy, config.h0 - depths]))
    pressed = sim.heights.copy()
    sim.step(np.column_stack([xy, above + 0.03]))
    return np.stack([pressed, sim.heights.copy()])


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
