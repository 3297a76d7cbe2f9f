"""Batched primitives of the unsafe region (Theorem 1) that give the per-call results bit for bit.

Each function here is the same values as a loop of services.perception.geometry /
services.fdii.scan_match calls, computed with fewer numpy calls:

- ``hbar_rows``: hbar(s) = max_l h_l(s), h_l(s) = a_l . s + b_l, from the same matrix product
  (one BLAS gemm: every row's h_l is the same floats whatever other rows are in the batch),
  the exact max taken along contiguous memory (max is exact: any order gives the same value).
- ``inside_any_blocks``: scan_match.inside_any (P cap (cup_m U_jm) with tolerance) for points
  stored as blocks sorted by y (the cells of each victim area a, row by row).
- ``convex_hull_many``: [convex_hull(p) for p in point sets], the Akl-Toussaint filter of all
  sets in one pass, then the same monotone chain / qhull run per set.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import QhullError

from services.perception.occupied_area import Area
from services.perception.geometry import _AT_DIRS, _monotone_chain, _qhull_vertices, convex_hull, hbar


def hbar_rows(points_xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """geometry.hbar(points_xy, a, b), the same floats: h = s a^T + b (the same gemm), and
    max_l h_l along the contiguous transposed copy (numpy's row-wise max over a few
    columns is several times slower than the column-wise one). One row (a gemv) or one
    plane: geometry.hbar itself."""
    if points_xy.shape[0] < 2 or a.shape[0] < 2:
        return hbar(points_xy, a, b)
    h = points_xy @ a.T
    h += b[None, :]
    return h.T.copy().max(axis=0)


#: scan_match.inside_any switches to bounding-box windows above this many points (and more
#: than one near area); below it every point is tested against every near area.
_WINDOW_MIN = 256


def inside_any_blocks(xy: np.ndarray, block_ends: list[int], areas: list[Area], tol_m: np.ndarray,
                      bounds: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """scan_match.inside_any(xy, areas, tol_m, bounds): points inside any U_jm (hbar_m(p) <= tol(p)).

    ``xy`` is stored in blocks (``block_ends``: the end of each), y non-decreasing within
    each block (the cells of one victim area, row by row). The same areas are tested (those
    within 1 m of the points' bounding box), each on the same window of points (its bounding
    box + 1.1 max(tol) + 1 um when there are more than _WINDOW_MIN points and more than one
    such area, else all points): a block whose bounding box misses an area's window has no
    point in it, and in a block the window's rows are one slice (searchsorted on y), so each
    block-area pair costs a few small calls instead of a pass over all points. A point is
    inside iff one area's test holds (an OR: the order areas are tried in is immaterial).
    """
    m = np.zeros(xy.shape[0], dtype=bool)
    if xy.shape[0] == 0 or not areas:
        return m
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    a_lo, a_hi = bounds
    near = np.nonzero(~((a_lo > hi + 1.0).any(axis=1) | (a_hi < lo - 1.0).any(axis=1)))[0]
    if near.size == 0:
        return m
    windowed = xy.shape[0] > _WINDOW_MIN and near.size > 1
    margin = 1.1 * float(tol_m.max()) + 1e-6 if windowed else np.inf
    w_lo, w_hi = a_lo[near] - margin, a_hi[near] + margin  # each near area's window
    starts = [0] + list(block_ends[:-1])
    for b0, b1 in zip(starts, block_ends):
        if b1 <= b0:
            continue
        blk = xy[b0:b1]
        ys = blk[:, 1]
        bx_lo, bx_hi = blk[:, 0].min(), blk[:, 0].max()
        hit = np.nonzero((w_lo[:, 0] <= bx_hi) & (bx_lo <= w_hi[:, 0]) & (w_lo[:, 1] <= ys[-1])
                         & (ys[0] <= w_hi[:, 1]))[0]
        if hit.size == 0:
            continue
        r0 = np.searchsorted(ys, w_lo[hit, 1], side="left").tolist()
        r1 = np.searchsorted(ys, w_hi[hit, 1], side="right").tolist()
        for k, s0, s1 in zip(hit.tolist(), r0, r1):
            if s1 <= s0:
                continue
            x = blk[s0:s1, 0]
            sel = (x >= w_lo[k, 0]) & (x <= w_hi[k, 0]) & ~m[b0 + s0:b0 + s1]
            idx = b0 + s0 + np.nonzero(sel)[0]
            if idx.size == 0:
                continue
            a = areas[int(near[k])]
            if a.empty:
                continue
            m[idx] = hbar_rows(xy[idx], a.a_l, a.b_l) <= tol_m[idx]
    return m


def convex_hull_many(point_sets: list[np.ndarray]) -> list[np.ndarray]:
    """[convex_hull(p) for p in point_sets] (the same arrays; each p an (n, 2) float64 array).

    convex_hull filters a set of more than 64 points (Akl-Toussaint: the points strictly
    inside the polygon of its 8 directional extremes, taken in index order, are dropped)
    before the monotone chain (<= 64 left) or qhull. Here that filter runs on all large sets
    at once: the same products s . d for the 8 directions (one gemm), the same first argmax
    per set and direction, and the same cross products e_x (p_y - v_y) - e_y (p_x - v_x)
    element by element (a set with fewer than 8 distinct extremes repeats its last edge,
    which leaves "outside some edge" unchanged). The chain / qhull then runs on each set's
    kept points as in convex_hull.
    """
    out: list[np.ndarray | None] = [None] * len(point_sets)
    big = [i for i, p in enumerate(point_sets) if p.shape[0] > 64]
    for i, p in enumerate(point_sets):
        if p.shape[0] <= 64:
            out[i] = convex_hull(p)
    if not big:
        return out  # type: ignore[return-value]
    counts = np.array([point_sets[i].shape[0] for i in big], dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    pts = np.concatenate([point_sets[i] for i in big])
    proj = pts @ _AT_DIRS.T
    g = np.repeat(np.arange(len(big)), counts)
    at_max = proj == np.maximum.reduceat(proj, starts, axis=0)[g]
    first = np.minimum.reduceat(np.where(at_max, np.arange(pts.shape[0])[:, None], pts.shape[0]), starts, axis=0)
    ext_idx = np.zeros((len(big), 8), dtype=np.int64)
    n_ext = np.zeros(len(big), dtype=np.int64)
    for j, row in enumerate(first.tolist()):
        e = sorted(set(row))
        n_ext[j] = len(e)
        ext_idx[j, :len(e)] = e
        ext_idx[j, len(e):] = e[-1]
    # edge k of a set: extreme k -> extreme k + 1 (cyclic over its own n_ext extremes); the
    # padded edges k >= n_ext repeat edge n_ext - 1 (ext_idx already repeats its vertex)
    k_nxt = (np.minimum(np.arange(8)[None, :], n_ext[:, None] - 1) + 1) % n_ext[:, None]
    ext = pts[ext_idx]  # (sets, 8, 2)
    e = pts[np.take_along_axis(ext_idx, k_nxt, axis=1)] - ext
    eg, vg = e[g], ext[g]
    cross = eg[:, :, 0] * (pts[:, 1, None] - vg[:, :, 1])
    cross -= eg[:, :, 1] * (pts[:, 0, None] - vg[:, :, 0])
    keep = (cross <= 1e-9).any(axis=1)
    for j, i in enumerate(big):
        p = point_sets[i]
        if n_ext[j] >= 3:
            k = keep[starts[j]:starts[j] + counts[j]]
            if not k.all():
                p = p[k]
        out[i] = _hull_tail(p)
    return out  # type: ignore[return-value]


def _hull_tail(pts: np.ndarray) -> np.ndarray:
    """convex_hull after its filter: the monotone chain for <= 64 points, else qhull (the
    chain if qhull fails on collinear or coincident points)."""
    if pts.shape[0] <= 64:
        return _monotone_chain(pts)
    try:
        vertices = _qhull_vertices(pts)
    except QhullError:
        return _monotone_chain(pts)
    return pts[vertices]
