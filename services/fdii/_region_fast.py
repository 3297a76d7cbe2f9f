"""Batched primitives of the unsafe region (Theorem 1) that give the per-call results bit for bit.

Each function here is the same values as a loop of services.perception.geometry /
services.fdii.scan_match calls, computed with fewer numpy calls:

- ``hbar_rows``: hbar(s) = max_l h_l(s), h_l(s) = a_l . s + b_l, from the same matrix product
  (one BLAS gemm: every row's h_l is the same floats whatever other rows are in the batch),
  the exact max taken along contiguous memory (max is exact: any order gives the same value).
- ``inside_any_blocks``: scan_match.inside_any (P cap (cup_m U_jm) with tolerance) for points
  stored as blocks sorted by y (the cells of each victim area a, row by row).
"""

from __future__ import annotations

import numpy as np

from services.perception.occupied_area import Area
from services.perception.geometry import hbar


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
