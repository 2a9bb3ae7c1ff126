"""Fresco-negative goals: the imprint a fresco fragment leaves in the sand.

The fragment lies with its flat painted face up, parallel to the sand and ``PAINTED_FACE_LIFT``
above its surface; the imprint is where the fragment's body reaches below the surface, its
depth at a cell given by the lowest point of the body over the cell centre. Two sources:

- a procedural fragment (irregular fractured outline, flat painted face, rough back, thickness
  5-30 mm, bounding box 40-100 mm), ``procedural_fresco_heights``;
- a real fragment mesh (OBJ, PLY, STL, read with trimesh), ``fragment_goal_from_mesh``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sandshape.errors import GoalFileError
from sandshape.goals.goal import Goal
from sandshape.goals.quantise import quantise_heights, quantise_params
from sandshape.goals.raster import cell_centres_mm, random_star_polygon, rasterise_polygon
from sandshape.goals.rules import MAX_GOAL_DEPTH
from sandshape.goals.viability import goal_rule_violations, make_viable
from sandshape.sim.config import SandConfig

#: Height of the painted face above the sand surface [m].
PAINTED_FACE_LIFT = 0.005

#: Range of a fragment's bounding-box sides [mm].
FRAGMENT_BBOX_MM = (40.0, 100.0)

#: Thickness range of a procedural fragment [mm].
FRAGMENT_THICKNESS_MM = (5.0, 30.0)

#: Coarse corners of a procedural fracture outline, before fracturing.
FRAGMENT_CORNERS = (6, 12)

#: Midpoint-displacement passes that make the outline jagged, and their relative amplitude.
FRACTURE_PASSES = 3
FRACTURE_AMPLITUDE = 0.12

_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


# -- procedural fragment -------------------------------------------------------------------


def fractured_outline(rng: np.random.Generator, n_corners: int) -> np.ndarray:
    """An irregular, jagged closed outline as (n, 2) ``(x, y)`` vertices of unit size.

    A random star polygon whose edges are broken by midpoint displacement along the edge
    normal, amplitude shrinking each pass, like a fracture line.
    """
    outline = random_star_polygon(rng, n_corners)
    amplitude = FRACTURE_AMPLITUDE
    for _ in range(FRACTURE_PASSES):
        nxt = np.roll(outline, -1, axis=0)
        edge = nxt - outline
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
        mid = (outline + nxt) / 2 + normal * rng.uniform(-amplitude, amplitude, (len(edge), 1))
        outline = np.stack([outline, mid], axis=1).reshape(-1, 2)
        amplitude /= 2
    return outline


def rough_back_field(
    rng: np.random.Generator, x_mm: np.ndarray, y_mm: np.ndarray, size_mm: float
) -> np.ndarray:
    """A smooth random field with fine roughness at the given points, values in about [-1, 1].

    A sum of 3-6 Gaussian bumps of random sign and width 0.15-0.5 x ``size_mm`` plus 10 %
    white roughness, standing for the broken back of a fragment.
    """
    n_bumps = int(rng.integers(3, 7))
    centres = rng.uniform(-size_mm / 2, size_mm / 2, (n_bumps, 2))
    widths = rng.uniform(0.15, 0.5, n_bumps) * size_mm
    amplitudes = rng.uniform(-1.0, 1.0, n_bumps)
    d2 = (x_mm[..., None] - centres[:, 0]) ** 2 + (y_mm[..., None] - centres[:, 1]) ** 2
    field = (amplitudes * np.exp(-d2 / (2 * widths**2))).sum(axis=-1)
    return field + 0.1 * rng.standard_normal(x_mm.shape)


def procedural_fresco_heights(
    rng: np.random.Generator, config: SandConfig | None = None
) -> tuple[np.ndarray, dict]:
    """Raw (not yet viable) imprint heights [m] of a procedural fragment, and its parameters.

    Returns
    -------
    heights : ndarray, shape (H, W)
        ``min(h0, h0 + lift - thickness)`` over the fragment's outline [m].
    params : dict
        Drawn bounding box, thickness range and corner count [mm].
    """
    config = config or SandConfig()
    width, height = rng.uniform(*FRAGMENT_BBOX_MM, size=2)
    n_corners = int(rng.integers(FRAGMENT_CORNERS[0], FRAGMENT_CORNERS[1] + 1))
    t_min = rng.uniform(FRAGMENT_THICKNESS_MM[0], 12.0)
    t_max = rng.uniform(max(t_min + 5.0, 15.0), FRAGMENT_THICKNESS_MM[1])
    outline = fractured_outline(rng, n_corners)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    outline = (outline - (lo + hi) / 2) / (hi - lo) * np.array([width, height])
    x, y, offset = cell_centres_mm(config, rng)
    inside = rasterise_polygon(outline, config, offset)
    field = rough_back_field(rng, x, y, max(width, height))
    if inside.any():
        f_in = field[inside]
        field = (field - f_in.min()) / max(f_in.max() - f_in.min(), 1e-12)
    thickness_mm = t_min + (t_max - t_min) * np.clip(field, 0.0, 1.0)
    depth_mm = np.where(inside, np.clip(thickness_mm - PAINTED_FACE_LIFT * 1e3, 0.0, None), 0.0)
    heights = config.h0 - depth_mm * 1e-3
    params = {
        "bbox_mm": [float(width), float(height)],
        "n_corners": n_corners,
        "thickness_mm": [float(t_min), float(t_max)],
        "lift_mm": PAINTED_FACE_LIFT * 1e3,
        "offset_mm": offset.tolist(),
    }
    return heights, params


# -- mesh fragment -------------------------------------------------------------------------


def load_fragment_mesh(path: str | Path):
    """Read a fragment mesh (OBJ, PLY, STL, anything trimesh reads) as one ``trimesh.Trimesh``.

    Raises
    ------
    GoalFileError
        If the file is missing, unreadable or holds no triangles.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise GoalFileError(f"mesh file not found: {path}")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as err:  # trimesh raises many types for bad files
        raise GoalFileError(f"{path}: cannot read the mesh ({type(err).__name__}: {err})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise GoalFileError(f"{path}: the file holds no triangle mesh")
    if not np.isfinite(mesh.vertices).all():
        raise GoalFileError(f"{path}: mesh vertices contain NaN or inf")
    return mesh


def _axis_vector(up_axis: str | Sequence[float]) -> np.ndarray:
    if isinstance(up_axis, str):
        text = up_axis.strip().lower()
        sign = -1.0 if text.startswith("-") else 1.0
        key = text.lstrip("+-")
        if key not in _AXES:
            raise GoalFileError(
                f"up axis must be x, y, z (optionally signed) or 3 numbers, got {up_axis!r}"
            )
        return sign * np.array(_AXES[key])
    vector = np.asarray(up_axis, dtype=np.float64).reshape(-1)
    if vector.shape != (3,) or not np.isfinite(vector).all() or np.linalg.norm(vector) == 0:
        raise GoalFileError(f"up axis must be a non-zero 3-vector, got {up_axis!r}")
    return vector / np.linalg.norm(vector)


def painted_face_normal(mesh) -> tuple[np.ndarray, str]:
    """Outward normal of the painted face: the flattest large face of the fragment.

    The largest coplanar facet group by area when it holds at least 5 % of the surface;
    otherwise (a noisy scan) the direction, among the principal axes and the normals of the
    largest triangles, that has the most surface area facing it within 10 degrees.

    Returns
    -------
    normal : ndarray, shape (3,)
    how : str
        "facet" or "normal-cluster".
    """
    areas = mesh.area_faces
    if len(mesh.facets) and mesh.facets_area.max() >= 0.05 * areas.sum():
        return np.asarray(mesh.facets_normal[int(np.argmax(mesh.facets_area))]), "facet"
    normals = mesh.face_normals
    axes = np.asarray(mesh.principal_inertia_vectors)
    largest = normals[np.argsort(areas)[-64:]]
    candidates = np.concatenate([axes, -axes, largest])
    facing = (normals @ candidates.T) > np.cos(np.radians(10.0))
    score = (areas[:, None] * facing).sum(axis=0)
    return candidates[int(np.argmax(score))], "normal-cluster"


def _rotation_to_up(normal: np.ndarray) -> np.ndarray:
    import trimesh

    return trimesh.geometry.align_vectors(normal, [0.0, 0.0, 1.0])[:3, :3]


def lowest_surface(
    vertices: np.ndarray, faces: np.ndarray, grid_shape: tuple[int, int], cell_size: float
) -> np.ndarray:
    """Lowest z of the triangles over each cell centre [m]; ``inf`` where none lies over it.

    Triangle rasterisation, vectorised over (triangle, covered cell) pairs: each triangle's xy
    bounding box gives its candidate cell centres, a barycentric test keeps those inside, and
    the interpolated z is min-reduced per cell. Vertical triangles (no xy area) are skipped;
    their neighbours cover the same cells.

    Parameters
    ----------
    vertices : ndarray, shape (V, 3)
        Box-frame coordinates [m] (x = columns, y = rows, z up from the floor).
    faces : ndarray of int, shape (F, 3)
    grid_shape : (int, int)
    cell_size : float
        [m]
    """
    rows, cols = grid_shape
    tri = vertices[faces]  # (F, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    flat_enough = np.abs(det) > 1e-18
    tri, det = tri[flat_enough], det[flat_enough]
    lo, hi = (
        tri[:, :, :2].min(axis=1) / cell_size - 0.5,
        tri[:, :, :2].max(axis=1) / cell_size - 0.5,
    )
    c0 = np.clip(np.ceil(lo[:, 0]), 0, cols).astype(np.int64)
    c1 = np.clip(np.floor(hi[:, 0]), -1, cols - 1).astype(np.int64)
    r0 = np.clip(np.ceil(lo[:, 1]), 0, rows).astype(np.int64)
    r1 = np.clip(np.floor(hi[:, 1]), -1, rows - 1).astype(np.int64)
    n_cols, n_rows = np.maximum(c1 - c0 + 1, 0), np.maximum(r1 - r0 + 1, 0)
    counts = n_cols * n_rows
    zmin = np.full(rows * cols, np.inf)
    total = int(counts.sum())
    if total == 0:
        return zmin.reshape(rows, cols)
    owner = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    row = r0[owner] + local // n_cols[owner]
    col = c0[owner] + local % n_cols[owner]
    px, py = (col + 0.5) * cell_size, (row + 0.5) * cell_size
    t = tri[owner]
    ax, ay, bx, by, cx, cy = t[:, 0, 0], t[:, 0, 1], t[:, 1, 0], t[:, 1, 1], t[:, 2, 0], t[:, 2, 1]
    d = det[owner]
    l1 = ((bx - px) * (cy - py) - (cx - px) * (by - py)) / d
    l2 = ((cx - px) * (ay - py) - (ax - px) * (cy - py)) / d
    l3 = 1.0 - l1 - l2
    eps = 1e-9
    inside = (l1 >= -eps) & (l2 >= -eps) & (l3 >= -eps)
    z = l1 * t[:, 0, 2] + l2 * t[:, 1, 2] + l3 * t[:, 2, 2]
    np.minimum.at(zmin, (row * cols + col)[inside], z[inside])
    return zmin.reshape(rows, cols)


def fragment_goal_from_mesh(
    path,
    config: SandConfig | None = None,
    rng: np.random.Generator | None = None,
    up_axis: str | Sequence[float] | None = None,
    scale_to_range: bool = True,
    unit: str = "mm",
    seed: int = -1,
) -> Goal:
    """The viable imprint of a fragment mesh laid painted face up above the sand.

    Parameters
    ----------
    path : str, Path or trimesh.Trimesh
        Mesh file (OBJ, PLY, STL) or an already loaded mesh.
    config : SandConfig, optional
        Box grid, cell size, h0, repose angle; default ``SandConfig()``.
    rng : numpy.random.Generator, optional
        When given, a uniform random yaw about the vertical and a sub-cell offset.
    up_axis : str or 3 numbers, optional
        Mesh-frame direction of the painted face's outward normal ("z", "-y", ...); default:
        found by ``painted_face_normal``.
    scale_to_range : bool
        Scale uniformly so that the larger horizontal side of the bounding box lies in
        ``FRAGMENT_BBOX_MM`` (only when it is outside).
    unit : {"mm", "cm", "m"}
        Length unit of the mesh coordinates.
    seed : int
        Recorded in the goal.

    Returns
    -------
    Goal
        Family "fresco"; depth clipped at ``MAX_GOAL_DEPTH`` then made viable.

    Raises
    ------
    GoalFileError
        Unreadable mesh, unknown unit or axis, a fragment too large for the goal rules when
        not scaled, or an imprint that breaks a goal rule.
    """
    import trimesh

    config = config or SandConfig()
    if isinstance(path, trimesh.Trimesh):
        mesh, name = path, "mesh"
    else:
        mesh, name = load_fragment_mesh(path), str(path)
    if unit not in _UNITS:
        raise GoalFileError(f"mesh unit must be one of {sorted(_UNITS)}, got {unit!r}")
    vertices = np.asarray(mesh.vertices, dtype=np.float64) * _UNITS[unit]
    if up_axis is None:
        normal, how = painted_face_normal(mesh)
    else:
        normal, how = _axis_vector(up_axis), "user"
    vertices = vertices @ _rotation_to_up(normal).T
    # Aligning the normal leaves the yaw arbitrary: turn the footprint's major axis onto x.
    spread = vertices[:, :2] - vertices[:, :2].mean(axis=0)
    major = np.linalg.eigh(spread.T @ spread)[1][:, -1]
    turn = -np.arctan2(major[1], major[0])
    vertices[:, :2] = vertices[:, :2] @ np.array(
        [[np.cos(turn), np.sin(turn)], [-np.sin(turn), np.cos(turn)]]
    )
    yaw = float(rng.uniform(0.0, 2 * np.pi)) if rng is not None else 0.0
    cos, sin = np.cos(yaw), np.sin(yaw)
    vertices[:, :2] = vertices[:, :2] @ np.array([[cos, sin], [-sin, cos]])
    span = vertices.max(axis=0) - vertices.min(axis=0)
    size_mm = float(span[:2].max()) * 1e3
    scale = 1.0
    if scale_to_range and size_mm > 0:
        target = float(np.clip(size_mm, *FRAGMENT_BBOX_MM))
        scale = target / size_mm
    elif size_mm > FRAGMENT_BBOX_MM[1]:
        raise GoalFileError(
            f"{name}: fragment is {size_mm:.0f} mm across, more than {FRAGMENT_BBOX_MM[1]:.0f} mm; "
            "check the unit or allow scaling"
        )
    vertices = vertices * scale
    rows, cols = config.grid_shape
    c = config.cell_size
    offset = rng.uniform(-c / 2, c / 2, size=2) if rng is not None else np.zeros(2)
    centre = (vertices.max(axis=0) + vertices.min(axis=0)) / 2
    vertices[:, 0] += cols * c / 2 + offset[0] - centre[0]
    vertices[:, 1] += rows * c / 2 + offset[1] - centre[1]
    vertices[:, 2] += config.h0 + PAINTED_FACE_LIFT - vertices[:, 2].max()
    bottom = lowest_surface(vertices, np.asarray(mesh.faces), config.grid_shape, c)
    depth = np.clip(config.h0 - bottom, 0.0, None)
    depth[~np.isfinite(bottom)] = 0.0
    raw_depth = float(depth.max())
    heights = quantise_heights(
        make_viable(config.h0 - np.minimum(depth, MAX_GOAL_DEPTH), config), config.h0
    )
    problems = goal_rule_violations(heights, config)
    if problems:
        raise GoalFileError(
            f"{name}: the fragment's imprint breaks the goal rules: {'; '.join(problems)}"
        )
    params = {
        "mesh": Path(name).name,
        "orientation": how,
        "painted_normal": np.round(normal, 6).tolist(),
        "yaw_rad": yaw,
        "scale": scale,
        "bbox_mm": (span[:2] * scale * 1e3).tolist(),
        "thickness_mm": float(span[2] * scale * 1e3),
        "raw_depth_mm": raw_depth * 1e3,
        "depth_clipped": bool(raw_depth > MAX_GOAL_DEPTH),
        "lift_mm": PAINTED_FACE_LIFT * 1e3,
        "offset_mm": (offset * 1e3).tolist(),
    }
    return Goal(heights, c, config.h0, "fresco", seed, quantise_params(params))
