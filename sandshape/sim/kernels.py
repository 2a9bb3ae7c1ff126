"""Compiled (numba) kernels of the granular simulator.

Everything here works on plain arrays in SI units (metres). ``sandshape.sim.sim.SandSim`` and
``sandshape.sim.relax.relax`` are the public entry points; these kernels are their engine.

Relaxation
----------
A pair of neighbouring cells is stable when its height difference is at most ``limit``
(``c * tan(theta)`` for 4-neighbours, ``sqrt(2) * c * tan(theta)`` for diagonals) plus a
tolerance. Every sweep moves sand synchronously (Jacobi) from the higher to the lower cell of
each unstable pair (see ``relax_region`` and ``_flow``). Every transfer is antisymmetric (``-f``
on one cell, ``+f`` on the other), so volume is conserved to float rounding, and no cell gives
away more than its largest excess, so none becomes negative.

Only a rectangle is swept: the bounding box of the cells that changed in the previous iteration,
grown by one cell. A pair can only turn unstable when one of its cells changes, so outside that
box nothing can be unstable; the result is exact on the whole grid, not only near the tool.

Tool
----
The footprint is the set of cells whose centres lie in the half-open rectangle
``[x - sx/2, x + sx/2) x [y - sy/2, y + sy/2)``; a tool whose size is a whole number of cells
covers exactly that many cells wherever it is (clipped to the box). Sand above the tool bottom
in the footprint is removed and added to the ring of cells around the footprint, weighted
towards the direction of motion. Footprint cells the tool touches are obstacles: they take part
in no relaxation while the tool is there.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Positions further than this many cells outside the grid are clamped before they are turned
# into integer indices (the tool is far outside the box either way; this avoids int overflow).
_FAR_CELLS = 1.0e6


@njit(cache=True, inline="always")
def _forward_pair(i, j, n, limit_orth, limit_diag):
    """Neighbour ``(k, m)`` of ``(i, j)`` in forward direction ``n`` and the pair's limit.

    The four forward directions (right, down, down-right, down-left) visit every 8-neighbour
    pair exactly once.
    """
    if n == 0:
        return i, j + 1, limit_orth
    if n == 1:
        return i + 1, j, limit_orth
    if n == 2:
        return i + 1, j + 1, limit_diag
    return i + 1, j - 1, limit_diag


@njit(cache=True, inline="always")
def _flow(excess, limit, gives, takes):
    """Sand moved from the higher cell of an unstable pair to the lower one [m].

    ``gives``: unstable pairs the higher cell gives to; ``takes``: unstable pairs the lower cell
    takes from (both >= 1). The base share ``excess / (1 + max(gives, takes))`` settles a lone
    pair exactly at the limit in one sweep, and so a column with eight lower neighbours or a
    pit fed from all sides. Alone it lets a surplus trickle down a slope at the limit by
    halving every sweep, a long tail down to the tolerance. Where the lower cell is fed by at
    most two cells (a slope, not a pit), ``min(excess, limit) / gives`` is added: the surplus
    then rolls down such a slope whole, and a lone pair (or two feeding one) still ends
    between level and its limit, never reversed. Pits get no extra share, so a collapsing hole
    fills lowest at its centre. No cell gives more than ``sum(excess) / gives <= max(excess)``,
    less than its height, so none turns negative.
    """
    extra = min(excess, limit) / gives if takes <= 2 else 0.0
    return (excess + extra) / (1.0 + max(gives, takes))


@njit(cache=True)
def relax_region(
    h, obstacle, down, up, delta, r0, r1, c0, c1, limit_orth, limit_diag, tol, max_iter
):
    """Settle the sand of one box in place, starting from the rectangle ``[r0, r1) x [c0, c1)``.

    Each sweep is synchronous (Jacobi): first every unstable pair (difference above its limit
    plus ``tol``) is counted at both of its cells, then every such pair moves ``_flow`` from its
    higher to its lower cell, all at once. Synchronous updates favour no direction, so a
    symmetric field stays symmetric (a sequential sweep drags sand along its visiting order).

    Parameters
    ----------
    h : (H, W) float64 array
        Heights [m], modified in place.
    obstacle : (H, W) bool array
        Cells that take part in no exchange (under the tool).
    down, up : (H, W) int32 arrays
        Scratch, all zero on entry and on return.
    delta : (H, W) float64 array
        Scratch, all zero on entry and on return.
    r0, r1, c0, c1 : int
        Rows ``[r0, r1)`` and columns ``[c0, c1)`` that may hold unstable pairs. Everything
        outside must be stable (the caller's invariant).
    limit_orth, limit_diag : float
        Largest stable difference between 4- and diagonal neighbours [m].
    tol : float
        Excess over the limit that still counts as stable [m].
    max_iter : int
        Cap on sweeps.

    Returns
    -------
    int
        Number of sweeps that moved sand; ``max_iter + 1`` when the cap stopped an unsettled
        field.
    """
    rows, cols = h.shape
    r0 = max(r0, 0)
    c0 = max(c0, 0)
    r1 = min(r1, rows)
    c1 = min(c1, cols)
    sweeps = 0
    while r0 < r1 and c0 < c1:
        # pass 1: count the unstable pairs of every cell; box of the cells involved
        nr0 = rows
        nr1 = -1
        nc0 = cols
        nc1 = -1
        for i in range(r0, r1):
            for j in range(c0, c1):
                if obstacle[i, j]:
                    continue
                hij = h[i, j]
                for n in range(4):
                    k, m, limit = _forward_pair(i, j, n, limit_orth, limit_diag)
                    if k >= r1 or m < c0 or m >= c1 or obstacle[k, m]:
                        continue
                    d = hij - h[k, m]
                    if d > limit + tol:
                        down[i, j] += 1
                        up[k, m] += 1
                    elif -d > limit + tol:
                        down[k, m] += 1
                        up[i, j] += 1
                    else:
                        continue
                    nr0 = min(nr0, i)
                    nr1 = max(nr1, k)
                    nc0 = min(nc0, j, m)
                    nc1 = max(nc1, j, m)
        if nr1 < 0:
            return sweeps
        if sweeps >= max_iter:
            for i in range(nr0, nr1 + 1):
                for j in range(nc0, nc1 + 1):
                    down[i, j] = 0
                    up[i, j] = 0
            return max_iter + 1
        sweeps += 1
        # pass 2: antisymmetric flows; both cells of an unstable pair lie in the box
        for i in range(nr0, nr1 + 1):
            for j in range(nc0, nc1 + 1):
                if down[i, j] == 0 and up[i, j] == 0:
                    continue
                hij = h[i, j]
                for n in range(4):
                    k, m, limit = _forward_pair(i, j, n, limit_orth, limit_diag)
                    if k > nr1 or m < nc0 or m > nc1 or obstacle[k, m]:
                        continue
                    d = hij - h[k, m]
                    if d > limit + tol:
                        f = _flow(d - limit, limit, down[i, j], up[k, m])
                        delta[i, j] -= f
                        delta[k, m] += f
                    elif -d > limit + tol:
                        f = _flow(-d - limit, limit, down[k, m], up[i, j])
                        delta[k, m] -= f
                        delta[i, j] += f
        # pass 3: apply, clear the scratch
        for i in range(nr0, nr1 + 1):
            for j in range(nc0, nc1 + 1):
                h[i, j] += delta[i, j]
                delta[i, j] = 0.0
                down[i, j] = 0
                up[i, j] = 0
        # only pairs touching a changed cell can have turned unstable
        r0 = max(nr0 - 1, 0)
        r1 = min(nr1 + 2, rows)
        c0 = max(nc0 - 1, 0)
        c1 = min(nc1 + 2, cols)
    return sweeps


@njit(cache=True, parallel=True)
def relax_batch(h, obstacle, limit_orth, limit_diag, tol, max_iter, sweeps):
    """Settle every box of ``h`` (B, H, W) in place over its whole grid; sweeps per box out."""
    n, rows, cols = h.shape
    for b in prange(n):
        down = np.zeros((rows, cols), dtype=np.int32)
        up = np.zeros((rows, cols), dtype=np.int32)
        delta = np.zeros((rows, cols), dtype=np.float64)
        sweeps[b] = relax_region(
            h[b], obstacle[b], down, up, delta, 0, rows, 0, cols,
            limit_orth, limit_diag, tol, max_iter,
        )  # fmt: skip


@njit(cache=True)
def _index_range(lo_edge, size, n_exact, cell, count):
    """Cells ``[a, b)`` whose centres lie in ``[lo_edge, lo_edge + size)``, clipped to the grid."""
    u = lo_edge / cell - 0.5
    u = min(max(u, -_FAR_CELLS), _FAR_CELLS)
    a = math.ceil(u)
    b = a + n_exact if n_exact > 0 else math.ceil(u + size / cell)
    a = min(max(a, 0), count)
    b = min(max(b, a), count)
    return a, b


@njit(cache=True)
def footprint(x, y, size_x, size_y, nx_exact, ny_exact, cell, rows, cols):
    """Footprint rectangle ``(i0, i1, j0, j1)`` (rows ``[i0, i1)``, columns ``[j0, j1)``)."""
    j0, j1 = _index_range(x - 0.5 * size_x, size_x, nx_exact, cell, cols)
    i0, i1 = _index_range(y - 0.5 * size_y, size_y, ny_exact, cell, rows)
    return i0, i1, j0, j1


@njit(cache=True)
def _ring_weight(i, j, x, y, ux, uy, a_h, a_v, cell):
    """Share weight of ring cell (i, j): even for pressing, forward for the horizontal motion
    (the positive dot product of its unit offset from the tool centre with the motion)."""
    ox = (j + 0.5) * cell - x
    oy = (i + 0.5) * cell - y
    norm = math.sqrt(ox * ox + oy * oy)
    dot = 0.0
    if norm > 0.0:
        dot = max((ox * ux + oy * uy) / norm, 0.0)
    return a_v + a_h * dot


@njit(cache=True)
def _displace(h, obstacle, x, y, z, i0, i1, j0, j1, ux, uy, a_h, a_v, cell):
    """Push the sand above the tool bottom into the ring; mark touched cells as obstacles.

    Returns the number of footprint cells the tool touches (bottom at or below the surface)
    and whether any sand moved.
    """
    rows, cols = h.shape
    if i0 >= i1 or j0 >= j1:
        return 0, False
    ri0 = max(i0 - 1, 0)
    ri1 = min(i1 + 1, rows)
    rj0 = max(j0 - 1, 0)
    rj1 = min(j1 + 1, cols)
    n_ring = (ri1 - ri0) * (rj1 - rj0) - (i1 - i0) * (j1 - j0)
    # The tool is in the sand when its bottom lies below the surface somewhere in or around its
    # footprint. Then every footprint cell is an obstacle, also those already dug below the tool
    # bottom: sand from the ring must not avalanche into the space the tool body fills.
    surface = -math.inf
    for i in range(ri0, ri1):
        for j in range(rj0, rj1):
            surface = max(surface, h[i, j])
    immersed = z < surface
    excess = 0.0
    touched = 0
    for i in range(i0, i1):
        for j in range(j0, j1):
            if h[i, j] >= z:
                if n_ring > 0 and h[i, j] > z:
                    excess += h[i, j] - z
                    h[i, j] = z
                obstacle[i, j] = True
                touched += 1
            elif immersed:
                obstacle[i, j] = True
    if excess <= 0.0:
        return touched, False
    # weights: even share for the downward (pressing) part of the motion, forward share for the
    # horizontal part (positive dot product of the unit offset with the motion direction)
    total_w = 0.0
    for i in range(ri0, ri1):
        for j in range(rj0, rj1):
            if i0 <= i < i1 and j0 <= j < j1:
                continue
            total_w += _ring_weight(i, j, x, y, ux, uy, a_h, a_v, cell)
    uniform = not total_w > 0.0
    if uniform:
        # only walls ahead: sand cannot vanish, so spread it over the whole ring
        total_w = float(n_ring)
    given = 0.0
    left = n_ring
    for i in range(ri0, ri1):
        for j in range(rj0, rj1):
            if i0 <= i < i1 and j0 <= j < j1:
                continue
            left -= 1
            if left == 0:
                # the last ring cell takes the remainder, so the ring receives exactly `excess`
                h[i, j] += excess - given
                break
            w = 1.0 if uniform else _ring_weight(i, j, x, y, ux, uy, a_h, a_v, cell)
            share = excess * (w / total_w)
            h[i, j] += share
            given += share
    return touched, True


@njit(cache=True)
def step_one(
    h,
    obstacle,
    down,
    up,
    delta,
    pos,
    target,
    fp,
    placed,
    full_relax,
    b,
    size_x,
    size_y,
    nx_exact,
    ny_exact,
    cell,
    limit_orth,
    limit_diag,
    tol,
    max_iter,
    sweep_step,
):
    """Advance box ``b``: sweep its tool from ``pos[b]`` to ``target[b]`` and settle the sand.

    Returns the number of footprint cells the tool touches at the end (0: not in sand).
    """
    hb = h[b]
    ob = obstacle[b]
    rows, cols = hb.shape
    tx = target[b, 0]
    ty = target[b, 1]
    tz = max(target[b, 2], 0.0)  # the tool cannot go below the floor
    placing = not placed[b]
    if placing:
        # first step after a reset: place the tool without sweeping, like a vertical press
        px = tx
        py = ty
        pz = tz
        placed[b] = True
    else:
        px = pos[b, 0]
        py = pos[b, 1]
        pz = pos[b, 2]
    dx = tx - px
    dy = ty - py
    dz = tz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    n_sub = 1
    ux = 0.0
    uy = 0.0
    a_h = 0.0
    a_v = 1.0  # no motion (placement, or standing still): spread evenly
    if dist > 0.0:
        n_sub = max(1, math.ceil(dist / sweep_step - 1e-9))
        dxy = math.sqrt(dx * dx + dy * dy)
        if dxy > 0.0:
            ux = dx / dxy
            uy = dy / dxy
        a_h = dxy / dist
        a_v = max(-dz, 0.0) / dist
    touched = 0
    # pending relaxation: rectangle that may hold unstable pairs (empty: rows, 0, cols, 0)
    r0 = rows
    r1 = 0
    c0 = cols
    c1 = 0
    if full_relax[b]:
        r0 = 0
        r1 = rows
        c0 = 0
        c1 = cols
        full_relax[b] = False
    q0 = fp[b, 0]
    q1 = fp[b, 1]
    p0 = fp[b, 2]
    p1 = fp[b, 3]
    i0, i1, j0, j1 = footprint(
        px + dx / n_sub, py + dy / n_sub, size_x, size_y, nx_exact, ny_exact, cell, rows, cols
    )
    for k in range(1, n_sub + 1):
        if k == n_sub:
            x = tx
            y = ty
            z = tz
        else:
            t = k / n_sub
            x = px + t * dx
            y = py + t * dy
            z = pz + t * dz
        # free the cells of the previous footprint: they may now collapse
        freed = 0
        for i in range(q0, q1):
            for j in range(p0, p1):
                if ob[i, j]:
                    freed += 1
                    ob[i, j] = False
        if k > 1:
            i0, i1, j0, j1 = footprint(x, y, size_x, size_y, nx_exact, ny_exact, cell, rows, cols)
        touched, moved = _displace(hb, ob, x, y, z, i0, i1, j0, j1, ux, uy, a_h, a_v, cell)
        same = q0 == i0 and q1 == i1 and p0 == j0 and p1 == j1
        if moved or freed != touched or (not same and freed + touched > 0):
            # cells that changed height or obstacle state: the previous footprint, the new one
            # and its ring; grown by one more cell for the pairs they form
            if q0 < q1 and p0 < p1:
                r0 = min(r0, q0 - 1)
                r1 = max(r1, q1 + 1)
                c0 = min(c0, p0 - 1)
                c1 = max(c1, p1 + 1)
            if i0 < i1 and j0 < j1:
                r0 = min(r0, i0 - 2)
                r1 = max(r1, i1 + 2)
                c0 = min(c0, j0 - 2)
                c1 = max(c1, j1 + 2)
        q0 = i0
        q1 = i1
        p0 = j0
        p1 = j1
        if k < n_sub:
            # while the next sub-step keeps this footprint (the tool only sinks or rises within
            # its cells), its sand joins this one's before the ring settles: one avalanche
            t = (k + 1) / n_sub
            i0, i1, j0, j1 = footprint(
                px + t * dx, py + t * dy, size_x, size_y, nx_exact, ny_exact, cell, rows, cols
            )
            if i0 == q0 and i1 == q1 and j0 == p0 and j1 == p1:
                continue
        if r0 < r1 and c0 < c1:
            relax_region(
                hb, ob, down[b], up[b], delta[b], r0, r1, c0, c1,
                limit_orth, limit_diag, tol, max_iter,
            )  # fmt: skip
            r0 = rows
            r1 = 0
            c0 = cols
            c1 = 0
    fp[b, 0] = q0
    fp[b, 1] = q1
    fp[b, 2] = p0
    fp[b, 3] = p1
    pos[b, 0] = tx
    pos[b, 1] = ty
    pos[b, 2] = tz
    return touched


@njit(cache=True)
def step_serial(
    h, obstacle, down, up, delta, pos, target, fp, placed, full_relax, touched,
    size_x, size_y, nx_exact, ny_exact, cell, limit_orth, limit_diag, tol, max_iter, sweep_step,
):  # fmt: skip
    """``step_one`` for every box, one after the other (lowest overhead for small batches)."""
    for b in range(h.shape[0]):
        touched[b] = step_one(
            h, obstacle, down, up, delta, pos, target, fp, placed, full_relax, b,
            size_x, size_y, nx_exact, ny_exact, cell, limit_orth, limit_diag, tol, max_iter,
            sweep_step,
        )  # fmt: skip


@njit(cache=True, parallel=True)
def step_parallel(
    h, obstacle, down, up, delta, pos, target, fp, placed, full_relax, touched,
    size_x, size_y, nx_exact, ny_exact, cell, limit_orth, limit_diag, tol, max_iter, sweep_step,
):  # fmt: skip
    """``step_one`` for every box, boxes spread over the CPU threads (independent, so bitwise
    the same result as ``step_serial``)."""
    for b in prange(h.shape[0]):
        touched[b] = step_one(
            h, obstacle, down, up, delta, pos, target, fp, placed, full_relax, b,
            size_x, size_y, nx_exact, ny_exact, cell, limit_orth, limit_diag, tol, max_iter,
            sweep_step,
        )  # fmt: skip


def empty_footprints(batch_size: int) -> np.ndarray:
    """``(B, 4)`` int64 footprint rectangles ``(i0, i1, j0, j1)``, all empty."""
    return np.zeros((batch_size, 4), dtype=np.int64)
