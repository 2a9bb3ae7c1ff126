"""Real depth images and calibration files: read them, with one clear error per bad input.

Depth images
------------
``.png``: 16-bit single-channel, depth in millimetres (``depth_scale`` metres per unit), 0 =
no return, as ZED, RealSense and ROS ``16UC1`` images are saved. ``.npy``: a 2-D float array of
depth in metres, NaN or 0 = no return. Images must be rectified (distortion-free).

Intrinsics
----------
JSON: ``width``, ``height`` and either ``fx, fy, cx, cy``, or ``K`` (3 x 3 or 9 numbers), or
``vfov_deg`` (square pixels, centred principal point). YAML: a ROS ``camera_calibration`` file
(``image_width``, ``image_height``, ``camera_matrix: {data: [...]}``, optional
``projection_matrix``) or a ``CameraInfo`` message (``width``, ``height``, ``K``/``k``, optional
``P``/``p``); the projection matrix (the rectified camera) wins over ``K`` when present.

Extrinsics
----------
JSON: the camera's optical frame (x right, y down, z forward) in the box frame (x, y from the
box corner, z above the floor; metres): ``position`` [x, y, z] plus one of ``rotation``
(3 x 3, camera axes as columns), ``quaternion`` [x, y, z, w] (ROS order), or ``look_at``
[x, y, z] (optional ``up``, default +z); or ``matrix``, a 4 x 4 homogeneous transform.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sandshape.errors import ConfigError, PerceptionInputError
from sandshape.perception.camera import Intrinsics, Pose

#: Metres per unit of a 16-bit depth PNG.
PNG_DEPTH_SCALE = 0.001

#: A depth above this [m] in a metres ``.npy`` is surely millimetres.
MAX_METRES = 20.0


def _exists(path: Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise PerceptionInputError(f"{path}: no such file")
    return path


# -- depth images ---------------------------------------------------------------------------


def read_depth(path: Path | str, depth_scale: float = PNG_DEPTH_SCALE) -> np.ndarray:
    """A depth image ``(h, w)`` float32 [m], NaN where there is no return."""
    path = _exists(Path(path))
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            data = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise PerceptionInputError(f"{path}: not a plain NumPy array file ({err})") from None
        if data.ndim != 2 or not np.issubdtype(data.dtype, np.floating):
            raise PerceptionInputError(
                f"{path}: a depth .npy must be a 2-D float array in metres, got "
                f"{data.dtype} of shape {data.shape}"
            )
        depth = data.astype(np.float32)
        if np.isinf(depth).any() or (np.nan_to_num(depth) < 0).any():
            raise PerceptionInputError(f"{path}: depths must be >= 0 m (NaN for no return)")
        if np.nanmax(depth, initial=0.0) > MAX_METRES:
            raise PerceptionInputError(
                f"{path}: depths up to {np.nanmax(depth):.0f} look like millimetres; a .npy "
                "depth image is in metres"
            )
    elif suffix == ".png":
        import imageio.v3 as iio

        try:
            data = iio.imread(path, plugin="pillow")
        except Exception as err:  # imageio and Pillow raise many kinds for a broken file
            reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise PerceptionInputError(f"{path}: cannot read the PNG ({reason})") from None
        if data.ndim != 2 or data.dtype != np.uint16:
            raise PerceptionInputError(
                f"{path}: a depth PNG must be 16-bit single-channel (millimetres), got "
                f"{data.dtype} of shape {data.shape}"
            )
        depth = data.astype(np.float32) * np.float32(depth_scale)
    else:
        raise PerceptionInputError(f"{path}: depth images are .png (16-bit, mm) or .npy (m)")
    depth[depth == 0] = np.nan
    return depth


def write_depth_png(path: Path | str, depth: np.ndarray, depth_scale: float = PNG_DEPTH_SCALE):
    """Write a depth image ``(h, w)`` [m] as a 16-bit PNG (NaN -> 0); returns the path."""
    import imageio.v3 as iio

    units = np.nan_to_num(np.asarray(depth, dtype=np.float64) / depth_scale, nan=0.0)
    if units.max(initial=0.0) > np.iinfo(np.uint16).max:
        raise ConfigError("depth too large for a 16-bit PNG at this scale")
    path = Path(path)
    iio.imwrite(path, np.round(units).astype(np.uint16), plugin="pillow")
    return path


# -- calibration files ----------------------------------------------------------------------


def _load_mapping(path: Path) -> dict:
    text = path.read_text()
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            data = json.loads(text)
        elif suffix in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            raise PerceptionInputError(f"{path}: calibration files are .json, .yaml or .yml")
    except (json.JSONDecodeError, ValueError) as err:
        raise PerceptionInputError(f"{path}: not valid {suffix[1:].upper()} ({err})") from None
    except Exception as err:  # yaml.YAMLError and friends
        if isinstance(err, PerceptionInputError):
            raise
        raise PerceptionInputError(f"{path}: not valid YAML ({err})".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise PerceptionInputError(f"{path}: expected a mapping of named fields at the top")
    return data


def _numbers(path: Path, name: str, value, count: int) -> np.ndarray:
    if isinstance(value, dict) and "data" in value:  # camera_calibration's {rows, cols, data}
        value = value["data"]
    try:
        array = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise PerceptionInputError(f"{path}: '{name}' must be numbers") from None
    if array.size != count or not np.all(np.isfinite(array)):
        raise PerceptionInputError(f"{path}: '{name}' must be {count} finite numbers")
    return array


def _first(data: dict, *names: str):
    for name in names:
        if name in data and data[name] is not None:
            return name, data[name]
    return None, None


def read_intrinsics(path: Path | str) -> Intrinsics:
    """Pinhole intrinsics from a JSON or ROS-style YAML file (see the module docstring)."""
    path = _exists(Path(path))
    data = _load_mapping(path)
    _, width = _first(data, "width", "image_width")
    _, height = _first(data, "height", "image_height")
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise PerceptionInputError(
            f"{path}: needs the image size as positive integers 'width'/'height' (or "
            "'image_width'/'image_height')"
        )
    try:
        if all(key in data for key in ("fx", "fy", "cx", "cy")):
            fx, fy, cx, cy = (float(data[key]) for key in ("fx", "fy", "cx", "cy"))
            return Intrinsics(width, height, fx, fy, cx, cy)
        name, proj = _first(data, "projection_matrix", "P", "p")
        if proj is not None:
            p = _numbers(path, name, proj, 12).reshape(3, 4)
            if p[0, 0] > 0 and p[1, 1] > 0:
                return Intrinsics(width, height, p[0, 0], p[1, 1], p[0, 2], p[1, 2])
        name, k = _first(data, "camera_matrix", "K", "k")
        if k is not None:
            k = _numbers(path, name, k, 9).reshape(3, 3)
            return Intrinsics(width, height, k[0, 0], k[1, 1], k[0, 2], k[1, 2])
        if "vfov_deg" in data:
            vfov = float(data["vfov_deg"])
            if not 0 < vfov < 180:
                raise PerceptionInputError(f"{path}: vfov_deg must lie in (0, 180)")
            return Intrinsics.from_fov(width, height, vfov)
    except (TypeError, ValueError, ConfigError) as err:
        if isinstance(err, PerceptionInputError):
            raise
        raise PerceptionInputError(f"{path}: {err}") from None
    raise PerceptionInputError(
        f"{path}: no intrinsics found: give fx, fy, cx, cy, or K, or vfov_deg"
    )


def _quaternion_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def read_pose(path: Path | str) -> Pose:
    """The camera pose in the box frame from a JSON file (see the module docstring)."""
    path = _exists(Path(path))
    data = _load_mapping(path)
    try:
        if "matrix" in data:
            m = _numbers(path, "matrix", data["matrix"], 16).reshape(4, 4)
            if not np.allclose(m[3], [0, 0, 0, 1]):
                raise PerceptionInputError(
                    f"{path}: 'matrix' must be homogeneous (last row 0 0 0 1)"
                )
            return Pose(m[:3, :3], m[:3, 3])
        if "position" not in data:
            raise PerceptionInputError(
                f"{path}: needs 'position' [x, y, z] in metres (or 'matrix')"
            )
        position = _numbers(path, "position", data["position"], 3)
        if "rotation" in data:
            return Pose(_numbers(path, "rotation", data["rotation"], 9).reshape(3, 3), position)
        if "quaternion" in data:
            q = _numbers(path, "quaternion", data["quaternion"], 4)
            if not math.isclose(float(np.linalg.norm(q)), 1.0, abs_tol=1e-3):
                raise PerceptionInputError(f"{path}: 'quaternion' [x, y, z, w] must have norm 1")
            return Pose(_quaternion_matrix(q), position)
        if "look_at" in data:
            up = _numbers(path, "up", data.get("up", [0, 0, 1]), 3)
            return Pose.look_at(position, _numbers(path, "look_at", data["look_at"], 3), up)
    except ConfigError as err:
        raise PerceptionInputError(f"{path}: {err}") from None
    raise PerceptionInputError(
        f"{path}: give 'rotation', 'quaternion' or 'look_at' with 'position'"
    )
