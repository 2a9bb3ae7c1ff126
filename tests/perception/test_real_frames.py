"""What a real frame has that a simulated one lacks: the tray's walls, the arm, distortion,
ROS-written calibration files."""

from __future__ import annotations

import numpy as np
import pytest
from perception_helpers import SAND, pit

from sandshape.perception import Camera, DepthRenderer, Occluders, Reconstructor
from sandshape.perception.config import NoiseConfig
from sandshape.perception.noise import apply_depth_noise

CAMERA = Camera.default(SAND)


def edge_ring(values: np.ndarray) -> np.ndarray:
    ring = np.zeros(values.shape, dtype=bool)
    ring[[0, -1], :] = ring[:, [0, -1]] = True
    return values[ring]


@pytest.mark.parametrize("noisy", [False, True])
def test_tray_walls_do_not_leak_into_the_edge_cells(noisy):
    heights = pit(0.012)
    depth = DepthRenderer(CAMERA, SAND, window=False).render(heights, Occluders.tray(SAND))
    if noisy:
        noise = NoiseConfig(dropout=0.0, flying_prob=0.0)
        depth = apply_depth_noise(depth, noise, np.array([7], dtype=np.uint64), np.zeros(1))
    observed = Reconstructor(CAMERA, SAND)(depth)
    error = np.abs(observed.heights[0] - heights[0])
    seen = observed.observed[0]
    # the margin keeps the edge cells observed, but the row along the wall nearest the camera,
    # which that wall's rim hides
    assert edge_ring(seen[:-1]).all()
    assert edge_ring(np.where(seen, error, 0.0)).max() < (2e-3 if noisy else 1e-6)
    # without the margin the wall faces raise the edge cells (what a user saw on a render)
    leaky = Reconstructor(CAMERA, SAND, wall_margin=0.0)(depth)
    assert edge_ring(np.abs(leaky.heights[0] - heights[0])).max() > 5e-3
