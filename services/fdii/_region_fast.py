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
    each block (the cells of one victim area, row by row). The same areas are tested in the
    same order (those within 1 m of the points' bounding box), each on the same points:
    those of its window (its bounding box + 1.1 max(tol) + 1 um when there are more than
    _WINDOW_MIN points and more than one such area, else all points) not yet inside an
    earlier area. Only the window is found differently: a block whose bounding box misses
    it has no point in it, and in a block its rows are one slice (searchsorted on y), so
    no pass over all points per area is needed. Each area's hbar is one product over the
    same rows as inside_any's (the same floats, even for a single row).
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
    ends = np.asarray(block_ends, dtype=np.int64)
    starts = np.concatenate(([0], ends[:-1]))
    full = np.nonzero(ends > starts)[0]
    s_full, e_full = starts[full], ends[full]
    b_lo = np.minimum.reduceat(xy, s_full, axis=0)
    b_hi = np.maximum.reduceat(xy, s_full, axis=0)
    # every (area, block) pair whose boxes meet, area by area; the window's rows of the block
    pu, pv = np.nonzero((w_lo[:, None, 0] <= b_hi[None, :, 0]) & (b_lo[None, :, 0] <= w_hi[:, None, 0])
                        & (w_lo[:, None, 1] <= b_hi[None, :, 1]) & (b_lo[None, :, 1] <= w_hi[:, None, 1]))
    if pu.size == 0:
        return m
    ys = xy[:, 1]
    r0 = np.empty(pu.size, dtype=np.int64)
    r1 = np.empty(pu.size, dtype=np.int64)
    for v in np.unique(pv).tolist():
        k = np.nonzero(pv == v)[0]
        s0, s1 = int(s_full[v]), int(e_full[v])
        r0[k] = s0 + np.searchsorted(ys[s0:s1], w_lo[pu[k], 1], side="left")
        r1[k] = s0 + np.searchsorted(ys[s0:s1], w_hi[pu[k], 1], side="right")
    x = xy[:, 0]
    wl, wh = w_lo[:, 0].tolist(), w_hi[:, 0].tolist()
    pu_l, r0_l, r1_l = pu.tolist(), r0.tolist(), r1.tolist()
    i = 0
    while i < len(pu_l):
        k = pu_l[i]
        j = i
        while j < len(pu_l) and pu_l[j] == k:
            j += 1
        spans = [(r0_l[q], r1_l[q]) for q in range(i, j) if r1_l[q] > r0_l[q]]
        i = j
        a = areas[int(near[k])]
        if not spans or a.empty:
            continue
        idx = np.arange(*spans[0]) if len(spans) == 1 else np.concatenate([np.arange(u, w) for u, w in spans])
        xi = x[idx]
        idx = idx[(xi >= wl[k]) & (xi <= wh[k]) & ~m[idx]]
        if idx.size:
            m[idx] = hbar_rows(xy[idx], a.a_l, a.b_l) <= tol_m[idx]
    return m
