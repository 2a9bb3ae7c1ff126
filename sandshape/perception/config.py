"""Configuration of the simulated depth camera and of the height-map reconstruction."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

from sandshape.errors import ConfigError


class Binning(str, Enum):
    """How the points that fall into one cell make its height."""

    MEAN = "mean"
    """Mean height of the cell's points (the default: least noisy)."""
    MIN = "min"
    """Lowest point (conservative for digging: never reports sand that is not there)."""
    MAX = "max"
    """Highest point."""


class Fill(str, Enum):
    """What an empty cell (no point: occluded, under the tool, or dropped) gets."""

    CONSTANT = "constant"
    """A constant (``fill_value``, default the flat-bed height ``h0``), as the paper's code."""
    NEAREST = "nearest"
    """The height of the nearest observed cell."""
    INTERPOLATE = "interpolate"
    """The harmonic (membrane) interpolant of the observed cells around the hole."""


@dataclass(frozen=True)
class CameraConfig:
    """A depth camera beside the box, looking at the centre of the sand surface.

    The default is the paper's ZED 2i-like camera: 0.37 m above the sand, 0.10 m outside the
    box's ``y = L`` edge, centred on it in x, 70 deg vertical field of view, depth valid from
    0.3 m to 1.0 m, at 448 x 252 pixels (the ZED's VGA 672 x 376 scaled by 2/3), which gives
    every inner cell of the default 32 x 32 box at least 6 pixels (14 on average; 4 on the far
    corner cells, whose points within 3 mm of the walls are dropped):
    every 1 cm cell is resolved, at under half the rays of VGA. The ``y = L`` side is the one
    opposite the robot arm, whose base stands in front of the ``y = 0`` edge: a camera there
    would sit where the forearm passes and lose up to two thirds of the box behind the arm.
    The MuJoCo model of the arm places its camera from this configuration too.

    Parameters
    ----------
    image_size : tuple of int
        ``(width, height)`` [px].
    vfov_deg : float
        Vertical field of view [deg]; square pixels.
    height_above_sand : float
        Camera centre above the flat sand surface ``h0`` [m].
    standoff : float
        Horizontal distance of the camera outside the box's ``y = L`` edge [m].
    near, far : float
        Valid depth range [m]; depths outside it are invalid pixels.
    """

    image_size: tuple[int, int] = (448, 252)
    vfov_deg: float = 70.0
    height_above_sand: float = 0.37
    standoff: float = 0.10
    near: float = 0.3
    far: float = 1.0

    def __post_init__(self) -> None:
        width, height = self.image_size
        checks = [
            (
                int(width) == width and int(height) == height and width >= 2 and height >= 2,
                f"image_size must be two integers >= 2 (width, height), got {self.image_size}",
            ),
            (0 < self.vfov_deg < 180, f"vfov_deg must lie in (0, 180), got {self.vfov_deg}"),
            (
                0 < self.near < self.far < math.inf,
                f"need 0 < near < far (finite), got near={self.near}, far={self.far}",
            ),
            (
                self.height_above_sand > 0 and math.isfinite(self.standoff),
                "height_above_sand must be > 0 m and standoff finite",
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)


@dataclass(frozen=True)
class NoiseConfig:
    """Depth-camera imperfections, drawn per episode from its generator.

    Applied in this order to the rendered depth image: flying pixels, depth noise, dropout.

    Parameters
    ----------
    depth_sigma_coeff : float
        Depth noise ``sigma = depth_sigma_coeff * depth**2`` [1/m], the stereo law
        ``sigma_z = z**2 sigma_d / (f b)``; 0.003 is a ZED 2i at VGA (focal length 268 px,
        baseline 0.12 m) with a 0.1 px disparity error: 0.75 mm at 0.5 m.
    dropout : float
        Probability that a pixel returns no depth.
    flying_prob : float
        Probability that a pixel at a depth edge (a 4-neighbour differs by more than
        ``edge_jump``) reports a depth blended uniformly between the two sides.
    edge_jump : float
        Depth difference that makes an edge [m].
    """

    depth_sigma_coeff: float = 0.003
    dropout: float = 0.02
    flying_prob: float = 0.5
    edge_jump: float = 0.01

    def __post_init__(self) -> None:
        if not (
            self.depth_sigma_coeff >= 0
            and 0 <= self.dropout < 1
            and 0 <= self.flying_prob <= 1
            and self.edge_jump > 0
        ):
            raise ConfigError(
                "noise needs depth_sigma_coeff >= 0, dropout in [0, 1), flying_prob in [0, 1] "
                f"and edge_jump > 0, got {self}"
            )


@dataclass(frozen=True)
class PerceptionConfig:
    """Camera, noise and reconstruction settings of the reconstructed height map ``H^R``.

    Parameters
    ----------
    camera : CameraConfig
        The depth camera.
    noise : NoiseConfig or None
        Camera imperfections; None renders exact depth.
    binning : Binning
        How a cell's points make its height.
    fill : Fill
        What an empty cell gets.
    fill_value : float or None
        Height of empty cells under ``Fill.CONSTANT`` [m]; None is the flat bed ``h0``.
    robot_margin : float
        Points within this distance of the tool (or another robot shape) are dropped as being
        on the robot [m].
    tool_height : float
        Height of the end-effector box above its bottom [m] (it occludes the sand).
    edge_filter : float or None
        Pixels whose depth differs from a 4-neighbour's by more than this are dropped as
        possible flying pixels [m]; None keeps all.
    """

    camera: CameraConfig = field(default_factory=CameraConfig)
    noise: NoiseConfig | None = None
    binning: Binning = Binning.MEAN
    fill: Fill = Fill.CONSTANT
    fill_value: float | None = None
    robot_margin: float = 0.005
    tool_height: float = 0.15
    edge_filter: float | None = 0.01

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "binning", Binning(self.binning))
            object.__setattr__(self, "fill", Fill(self.fill))
        except ValueError as err:
            raise ConfigError(str(err)) from None
        if not (self.robot_margin >= 0 and self.tool_height > 0):
            raise ConfigError("robot_margin must be >= 0 m and tool_height > 0 m")
        if self.edge_filter is not None and not self.edge_filter > 0:
            raise ConfigError(f"edge_filter must be > 0 m or None, got {self.edge_filter}")
        if self.fill_value is not None and not math.isfinite(self.fill_value):
            raise ConfigError(f"fill_value must be finite, got {self.fill_value}")
