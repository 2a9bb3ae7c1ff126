"""Compiled (numba) kernels of the depth camera: ray casting, point binning, noise, hole filling.

Everything here works on plain arrays in the box frame (metres; x, y from the box corner, z
above the floor). ``DepthRenderer``, ``Reconstructor`` and ``apply_depth_noise`` are the public
entry points; these kernels are their engine.

Surface
-------
The sand surface is the triangulated height field through the cell centres, the surface MuJoCo
builds from an ``hfield`` with one sample per cell: vertex ``(r, s)`` of the padded vertex grid
(``H + 2`` x ``W + 2``, edge cells repeated so the surface covers the whole box) lies at
``x = (s - 1/2) c``, ``y = (r - 1/2) c``; each quad is split along its ``(0, 0)``-``(1, 1)``
diagonal. A ray is clipped to the field's bounding box (its top at the box's highest sand) and
walked quad by quad (a 2-D DDA); in each quad the ray is split at the diagonal and intersected
exactly with the plane of each triangle, so the first hit is exact to float rounding.

Occluders
---------
Axis-aligned boxes ``[x0, y0, z0, x1, y1, z1]`` (the tool) and capsules
``[ax, ay, az, bx, by, bz, radius]`` (arm links), per batch item; rows with a NaN are absent.

Depth
-----
Ray directions are scaled so that their component along the optical axis is 1: the ray
parameter ``t`` of a hit is its depth (z in the camera frame), what depth cameras report.
Invalid pixels (no hit, or depth outside the clip range) are NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

# Cached where a cache can be written, else compiled at import (a read-only install).
from sandshape.sim.kernels import _compile

MEAN, MIN, MAX = 0, 1, 2  # binning modes, as in ``Binning``


# -- ray casting ----------------------------------------------------------------------------


@_compile(inline="always", error_model="numpy")
def _slab(o, inv, lo, hi, t0, t1):
    """Clip ``[t0, t1]`` to the slab ``lo <= o + t d <= hi`` (``inv = 1 / d``, inf for d = 0);
    empty when t0 > t1."""
    if math.isinf(inv):
        if o < lo or o > hi:
            return 1.0, 0.0
        return t0, t1
    ta = (lo - o) * inv
    tb = (hi - o) * inv
    if ta > tb:
        ta, tb = tb, ta
    return max(t0, ta), min(t1, tb)


@_compile(inline="always", error_model="numpy")
def _triangle_hit(ox, oy, oz, dx, dy, dz, ta, tb, x0, y0, ic, a, bu, bv):
    """First ``t`` in ``[ta, tb]`` where the ray meets ``z = a + bu u + bv v`` (else inf);
    ``u = (x - x0) / c``, ``v = (y - y0) / c``, ``ic = 1 / c``."""
    fa = oz + ta * dz - a - (bu * (ox + ta * dx - x0) + bv * (oy + ta * dy - y0)) * ic
    fb = oz + tb * dz - a - (bu * (ox + tb * dx - x0) + bv * (oy + tb * dy - y0)) * ic
    if fa >= 0.0 and fb <= 0.0:
        if fa == fb:
            return ta
        return ta + (tb - ta) * fa / (fa - fb)
    return math.inf


@_compile(inline="always", error_model="numpy")
def _quad_hit(fields, item, r, s, ox, oy, oz, dx, dy, dz, ta, tb, c, ic):
    """First hit in ``[ta, tb]`` with the two triangles of quad ``(r, s)`` (else inf)."""
    h00 = fields[item, r, s]
    h10 = fields[item, r, s + 1]
    h01 = fields[item, r + 1, s]
    h11 = fields[item, r + 1, s + 1]
    top = max(max(h00, h10), max(h01, h11))
    if min(oz + ta * dz, oz + tb * dz) > top:
        return math.inf
    x0 = (s - 0.5) * c
    y0 = (r - 0.5) * c
    # g = (u - v) c says which side of the diagonal; split the segment where it changes sign
    ga = (ox + ta * dx - x0) - (oy + ta * dy - y0)
    gb = (ox + tb * dx - x0) - (oy + tb * dy - y0)
    tm = tb
    if (ga > 0.0 and gb < 0.0) or (ga < 0.0 and gb > 0.0):
        tm = ta + (tb - ta) * ga / (ga - gb)
    t = _half_hit(ox, oy, oz, dx, dy, dz, ta, tm, ga + gb if tm == tb else ga, x0, y0, ic,
                  h00, h10, h01, h11)  # fmt: skip
    if t < math.inf or tm == tb:
        return t
    return _half_hit(ox, oy, oz, dx, dy, dz, tm, tb, gb, x0, y0, ic, h00, h10, h01, h11)


@_compile(inline="always", error_model="numpy")
def _half_hit(ox, oy, oz, dx, dy, dz, t0, t1, g, x0, y0, ic, h00, h10, h01, h11):
    """Hit in ``[t0, t1]`` with the triangle on side ``g`` (sign of ``u - v``) of the diagonal."""
    if g >= 0.0:  # u >= v: triangle (0,0), (1,0), (1,1)
        return _triangle_hit(ox, oy, oz, dx, dy, dz, t0, t1, x0, y0, ic, h00, h10 - h00,
                             h11 - h10)  # fmt: skip
    # v > u: triangle (0,0), (0,1), (1,1)
    return _triangle_hit(ox, oy, oz, dx, dy, dz, t0, t1, x0, y0, ic, h00, h11 - h01, h01 - h00)


@_compile(inline="always", error_model="numpy")
def _field_hit(fields, item, ztop, c, ox, oy, oz, dx, dy, dz, ix, iy, iz):
    """Ray parameter of the first hit with the padded height field (inf when none);
    ``ix, iy, iz`` are the inverse direction components (inf for 0): divisions are slow."""
    # (indices, not a view fields[item]: a view per ray costs reference counting)
    rows = fields.shape[1] - 1  # quads per axis
    cols = fields.shape[2] - 1
    ic = 1.0 / c
    t0, t1 = _slab(ox, ix, -0.5 * c, (cols - 0.5) * c, 0.0, math.inf)
    t0, t1 = _slab(oy, iy, -0.5 * c, (rows - 0.5) * c, t0, t1)
    t0, t1 = _slab(oz, iz, -1.0, ztop, t0, t1)
    if t0 > t1:
        return math.inf
    x = ox + t0 * dx
    y = oy + t0 * dy
    s = min(max(int(math.floor(x * ic + 0.5)), 0), cols - 1)
    r = min(max(int(math.floor(y * ic + 0.5)), 0), rows - 1)
    step_s = 1 if dx > 0.0 else -1
    step_r = 1 if dy > 0.0 else -1
    if dx != 0.0:
        next_s = ((s + (1 if dx > 0.0 else 0) - 0.5) * c - ox) * ix
        delta_s = c * abs(ix)
    else:
        next_s = math.inf
        delta_s = math.inf
    if dy != 0.0:
        next_r = ((r + (1 if dy > 0.0 else 0) - 0.5) * c - oy) * iy
        delta_r = c * abs(iy)
    else:
        next_r = math.inf
        delta_r = math.inf
    t = t0
    while t <= t1:
        t_end = min(min(next_s, next_r), t1)
        hit = _quad_hit(fields, item, r, s, ox, oy, oz, dx, dy, dz, t, t_end, c, ic)
        if hit < math.inf:
            return hit
        if next_s < next_r:
            s += step_s
            t = next_s
            next_s += delta_s
        else:
            r += step_r
            t = next_r
            next_r += delta_r
        if s < 0 or s >= cols or r < 0 or r >= rows or t_end >= t1:
            break
    return math.inf


@_compile(inline="always", error_model="numpy")
def _box_hit(boxes, item, q, ox, oy, oz, ix, iy, iz):
    """Entry ``t >= 0`` of the ray into box ``q = [x0, y0, z0, x1, y1, z1]`` (else inf)."""
    if math.isnan(boxes[item, q, 0]):
        return math.inf
    t0, t1 = _slab(ox, ix, boxes[item, q, 0], boxes[item, q, 3], 0.0, math.inf)
    t0, t1 = _slab(oy, iy, boxes[item, q, 1], boxes[item, q, 4], t0, t1)
    t0, t1 = _slab(oz, iz, boxes[item, q, 2], boxes[item, q, 5], t0, t1)
    return t0 if t0 <= t1 else math.inf


@_compile(inline="always", error_model="numpy")
def _capsule_hit(capsules, item, q, ox, oy, oz, dx, dy, dz):
    """Entry ``t >= 0`` of the ray into capsule ``q = [a, b, radius]`` (else inf)."""
    ax, ay, az = capsules[item, q, 0], capsules[item, q, 1], capsules[item, q, 2]
    if math.isnan(ax):
        return math.inf
    bx, by, bz = capsules[item, q, 3], capsules[item, q, 4], capsules[item, q, 5]
    rad = capsules[item, q, 6]
    norm = math.sqrt(dx * dx + dy * dy + dz * dz)
    rx, ry, rz = dx / norm, dy / norm, dz / norm  # unit direction; t / norm at the end
    bax, bay, baz = bx - ax, by - ay, bz - az
    oax, oay, oaz = ox - ax, oy - ay, oz - az
    baba = bax * bax + bay * bay + baz * baz
    bard = bax * rx + bay * ry + baz * rz
    baoa = bax * oax + bay * oay + baz * oaz
    rdoa = rx * oax + ry * oay + rz * oaz
    oaoa = oax * oax + oay * oay + oaz * oaz
    a = baba - bard * bard
    b = baba * rdoa - baoa * bard
    cc = baba * oaoa - baoa * baoa - rad * rad * baba
    h = b * b - a * cc
    if h >= 0.0 and a > 0.0:
        t = (-b - math.sqrt(h)) / a
        y = baoa + t * bard
        if 0.0 < y < baba and t >= 0.0:
            return t / norm
    # the end spheres
    best = math.inf
    for end in range(2):
        qx = ox - (ax if end == 0 else bx)
        qy = oy - (ay if end == 0 else by)
        qz = oz - (az if end == 0 else bz)
        b = rx * qx + ry * qy + rz * qz
        cc = qx * qx + qy * qy + qz * qz - rad * rad
        h = b * b - cc
        if h >= 0.0:
            t = -b - math.sqrt(h)
            if 0.0 <= t < best:
                best = t
    return best / norm


@_compile(inline="always", error_model="numpy")
def _cast(fields, ztop, c, origin, dirs, pixels, boxes, out, k):
    """Ray parameter of ray ``k`` of the flattened (item, pixel) list into ``out`` (inf: none);
    the height field and the boxes only (capsules: ``_finish``)."""
    n_pix = pixels.shape[0]
    item = k // n_pix
    p = k - item * n_pix
    ox, oy, oz = origin[0], origin[1], origin[2]
    dx, dy, dz = dirs[p, 0], dirs[p, 1], dirs[p, 2]
    ix = 1.0 / dx if dx != 0.0 else math.inf
    iy = 1.0 / dy if dy != 0.0 else math.inf
    iz = 1.0 / dz if dz != 0.0 else math.inf
    t = _field_hit(fields, item, ztop[item], c, ox, oy, oz, dx, dy, dz, ix, iy, iz)
    for q in range(boxes.shape[1]):
        t = min(t, _box_hit(boxes, item, q, ox, oy, oz, ix, iy, iz))
    out[item, pixels[p]] = t


@_compile(inline="always", error_model="numpy")
def _finish(origin, dirs, pixels, capsules, near, far, out, k):
    """Nearer capsule hits, then depths outside ``[near, far]`` (and misses) become NaN.

    A pass of its own: with the capsule test in ``_cast``'s loop, numba compiles that loop
    about twice as slow even when there are no capsules.
    """
    n_pix = pixels.shape[0]
    item = k // n_pix
    p = k - item * n_pix
    t = out[item, pixels[p]]
    for q in range(capsules.shape[1]):
        t = min(t, _capsule_hit(capsules, item, q, origin[0], origin[1], origin[2], dirs[p, 0],
                                dirs[p, 1], dirs[p, 2]))  # fmt: skip
    out[item, pixels[p]] = t if near <= t <= far else np.nan


# cast_parallel and cast_serial repeat one loop on purpose, for the reason given beside
# step_serial/step_parallel in sandshape/sim/kernels.py: numba needs one function per execution
# mode, and one body compiled twice shares a cache entry (numba issue #6845).
@_compile(parallel=True, error_model="numpy")
def cast_parallel(fields, ztop, c, origin, dirs, pixels, boxes, capsules, near, far, out):
    """Depth images ``out`` (B, h * w), float32, of every listed pixel: all threads."""
    n = out.shape[0] * pixels.shape[0]
    for k in prange(n):
        _cast(fields, ztop, c, origin, dirs, pixels, boxes, out, k)
    for k in prange(n):
        _finish(origin, dirs, pixels, capsules, near, far, out, k)


@_compile(error_model="numpy")
def cast_serial(fields, ztop, c, origin, dirs, pixels, boxes, capsules, near, far, out):
    """Same as ``cast_parallel`` on one thread (small batches: no wait for a busy core)."""
    n = out.shape[0] * pixels.shape[0]
    for k in range(n):
        _cast(fields, ztop, c, origin, dirs, pixels, boxes, out, k)
    for k in range(n):
        _finish(origin, dirs, pixels, capsules, near, far, out, k)


# -- points to cells ------------------------------------------------------------------------


@_compile(inline="always", error_model="numpy")
def _on_robot(boxes, capsules, item, x, y, z, margin):
    for q in range(boxes.shape[1]):
        b = boxes[item, q]
        if (
            b[0] - margin <= x <= b[3] + margin
            and b[1] - margin <= y <= b[4] + margin
            and b[2] - margin <= z <= b[5] + margin
        ):
            return True
    for q in range(capsules.shape[1]):
        cap = capsules[item, q]
        if math.isnan(cap[0]):
            continue
        bax, bay, baz = cap[3] - cap[0], cap[4] - cap[1], cap[5] - cap[2]
        px, py, pz = x - cap[0], y - cap[1], z - cap[2]
        baba = bax * bax + bay * bay + baz * baz
        s = (px * bax + py * bay + pz * baz) / baba if baba > 0.0 else 0.0
        s = min(max(s, 0.0), 1.0)
        ex, ey, ez = px - s * bax, py - s * bay, pz - s * baz
        reach = cap[6] + margin
        if ex * ex + ey * ey + ez * ez <= reach * reach:
            return True
    return False


@_compile(inline="always", error_model="numpy")
def _at_edge(depth, item, p, width, n_pix, d, edge_jump):
    """A 4-neighbour's depth differs by more than ``edge_jump``: a possible flying pixel."""
    v = p // width
    u = p - v * width
    if u > 0 and abs(depth[item, p - 1] - d) > edge_jump:
        return True
    if u < width - 1 and abs(depth[item, p + 1] - d) > edge_jump:
        return True
    if v > 0 and abs(depth[item, p - width] - d) > edge_jump:
        return True
    return p + width < n_pix and abs(depth[item, p + width] - d) > edge_jump


@_compile(inline="always", error_model="numpy")
def _bin_item(depth, origin, dirs, c, zmax, wall, boxes, capsules, margin, near, far, mode,
              width, edge_jump, item, heights, counts):  # fmt: skip
    rows, cols = heights.shape[1], heights.shape[2]
    n_pix = depth.shape[1]
    for p in range(n_pix):
        z_cam = depth[item, p]
        if not (near <= z_cam <= far):  # also NaN
            continue
        if edge_jump > 0.0 and _at_edge(depth, item, p, width, n_pix, z_cam, edge_jump):
            continue
        x = origin[0] + z_cam * dirs[p, 0]
        y = origin[1] + z_cam * dirs[p, 1]
        z = origin[2] + z_cam * dirs[p, 2]
        # ``wall``: points this close to a wall's inner face in x or y may lie on the face
        if not (
            wall <= x < cols * c - wall and wall <= y < rows * c - wall and -margin <= z <= zmax
        ):
            continue
        if _on_robot(boxes, capsules, item, x, y, z, margin):
            continue
        i = min(int(y / c), rows - 1)
        j = min(int(x / c), cols - 1)
        n = counts[item, i, j]
        if n == 0:
            heights[item, i, j] = z
        elif mode == MEAN:
            heights[item, i, j] += z
        elif mode == MIN:
            heights[item, i, j] = min(heights[item, i, j], z)
        else:
            heights[item, i, j] = max(heights[item, i, j], z)
        counts[item, i, j] = n + 1
    if mode == MEAN:
        for i in range(rows):
            for j in range(cols):
                if counts[item, i, j] > 1:
                    heights[item, i, j] /= counts[item, i, j]


@_compile(error_model="numpy")
def bin_points_serial(depth, origin, dirs, c, zmax, wall, boxes, capsules, margin, near, far,
                      mode, width, edge_jump, heights, counts):  # fmt: skip
    """Same as ``bin_points`` on one thread."""
    for item in range(depth.shape[0]):
        _bin_item(depth, origin, dirs, c, zmax, wall, boxes, capsules, margin, near, far, mode,
                  width, edge_jump, item, heights, counts)  # fmt: skip


@_compile(parallel=True, error_model="numpy")
def bin_points(depth, origin, dirs, c, zmax, wall, boxes, capsules, margin, near, far, mode,
               width, edge_jump, heights, counts):  # fmt: skip
    """Bin the depth pixels of every item into cell heights (mean, min or max) and counts.

    ``depth`` (B, P) float32 [m], ``dirs`` (P, 3) world ray directions of unit optical-axis
    component; points outside the box shrunk by ``wall`` in x and y (the walls' inner faces),
    above ``zmax`` or within ``margin`` of a robot shape are dropped. ``heights`` (B, H, W) and
    ``counts`` must be zero on entry; empty cells stay 0.
    """
    for item in prange(depth.shape[0]):
        _bin_item(depth, origin, dirs, c, zmax, wall, boxes, capsules, margin, near, far, mode,
                  width, edge_jump, item, heights, counts)  # fmt: skip


# -- noise ----------------------------------------------------------------------------------

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@_compile(inline="always", error_model="numpy")
def _splitmix(x):
    """SplitMix64 finaliser: a well-mixed 64-bit hash of ``x``."""
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@_compile(inline="always", error_model="numpy")
def _uniform(key, stream):
    """Uniform in (0, 1) from ``key`` and a small stream number (counter-based)."""
    z = _splitmix(key ^ (np.uint64(stream) * _MIX1))
    return ((z >> np.uint64(11)) + np.uint64(1)) * (1.0 / 9007199254740994.0)


@_compile(inline="always", error_model="numpy")
def _noise_item(clean, out, item, seed, frame, width, sigma_coeff, dropout, flying, edge_jump):
    n_pix = clean.shape[1]
    base = _splitmix(seed ^ _splitmix(frame))
    for p in range(n_pix):
        d = clean[item, p]
        if math.isnan(d):
            out[item, p] = d
            continue
        key = _splitmix(base ^ np.uint64(p))
        if flying > 0.0:
            # the neighbour across the largest depth jump: a stereo matcher blends the two
            v = p // width
            u = p - v * width
            other = d
            for q in range(4):
                if q == 0 and u > 0:
                    nb = clean[item, p - 1]
                elif q == 1 and u < width - 1:
                    nb = clean[item, p + 1]
                elif q == 2 and v > 0:
                    nb = clean[item, p - width]
                elif q == 3 and p + width < n_pix:
                    nb = clean[item, p + width]
                else:
                    continue
                if not math.isnan(nb) and abs(nb - d) > abs(other - d):
                    other = nb
            if abs(other - d) > edge_jump and _uniform(key, 1) < flying:
                d = d + _uniform(key, 2) * (other - d)
        if sigma_coeff > 0.0:
            # Box-Muller: one standard normal from two uniforms
            g = math.sqrt(-2.0 * math.log(_uniform(key, 3))) * math.cos(
                2.0 * math.pi * _uniform(key, 4)
            )
            d = d + sigma_coeff * d * d * g
        if dropout > 0.0 and _uniform(key, 5) < dropout:
            d = np.nan
        out[item, p] = d


@_compile(error_model="numpy")
def depth_noise(clean, out, seeds, frames, width, sigma_coeff, dropout, flying, edge_jump):
    """Noisy copy ``out`` of depth images ``clean`` (B, h * w); item b's draws depend only on
    ``seeds[b]``, ``frames[b]`` and the pixel, so batching never changes them.

    One thread on purpose: numba's parallel build of this loop measured 3x slower per box at
    B = 64 (same results), and the serial one costs about 0.5 ms per box.
    """
    for item in range(clean.shape[0]):
        _noise_item(clean, out, item, seeds[item], frames[item], width, sigma_coeff, dropout,
                    flying, edge_jump)  # fmt: skip


# -- hole filling ---------------------------------------------------------------------------


@_compile(parallel=True, error_model="numpy")
def harmonic_fill(heights, known, max_iter, tol):
    """Fill unknown cells with the harmonic (membrane) interpolant of the known ones.

    Gauss-Seidel with over-relaxation on the 4-neighbour Laplace equation, the box edges
    reflecting (no flux); ``heights`` holds a starting guess (nearest fill) and is updated in
    place; stops when no cell changes by more than ``tol`` [m] or after ``max_iter`` sweeps.
    """
    rows, cols = heights.shape[1], heights.shape[2]
    omega = 1.8
    for item in prange(heights.shape[0]):
        for _ in range(max_iter):
            change = 0.0
            for i in range(rows):
                for j in range(cols):
                    if known[item, i, j]:
                        continue
                    total = 0.0
                    n = 0
                    if i > 0:
                        total += heights[item, i - 1, j]
                        n += 1
                    if i < rows - 1:
                        total += heights[item, i + 1, j]
                        n += 1
                    if j > 0:
                        total += heights[item, i, j - 1]
                        n += 1
                    if j < cols - 1:
                        total += heights[item, i, j + 1]
                        n += 1
                    step = omega * (total / n - heights[item, i, j])
                    heights[item, i, j] += step
                    change = max(change, abs(step))
            if change <= tol:
                break
