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


def _lex(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(first, second) as complex numbers first + i second, set part by part (no arithmetic:
    both exact, infinities kept), which numpy compares lexicographically."""
    out = np.empty(first.shape, dtype=np.complex128)
    out.real = first
    out.imag = second
    return out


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
    # each block's bounding box (reduceat: an (n, 2) min over axis 0 is ~30x slower), and all points'
    ends = np.asarray(block_ends, dtype=np.int64)
    starts = np.concatenate(([0], ends[:-1]))
    full = np.nonzero(ends > starts)[0]
    s_full, e_full = starts[full], ends[full]
    b_lo = np.minimum.reduceat(xy, s_full, axis=0)
    b_hi = np.maximum.reduceat(xy, s_full, axis=0)
    lo, hi = b_lo.min(axis=0), b_hi.max(axis=0)
    a_lo, a_hi = bounds
    near = np.nonzero(~((a_lo > hi + 1.0).any(axis=1) | (a_hi < lo - 1.0).any(axis=1)))[0]
    if near.size == 0:
        return m
    windowed = xy.shape[0] > _WINDOW_MIN and near.size > 1
    margin = 1.1 * float(tol_m.max()) + 1e-6 if windowed else np.inf
    w_lo, w_hi = a_lo[near] - margin, a_hi[near] + margin  # each near area's window
    # every (area, block) pair whose boxes meet, area by area; the window's rows of the block
    pu, pv = np.nonzero((w_lo[:, None, 0] <= b_hi[None, :, 0]) & (b_lo[None, :, 0] <= w_hi[:, None, 0])
                        & (w_lo[:, None, 1] <= b_hi[None, :, 1]) & (b_lo[None, :, 1] <= w_hi[:, None, 1]))
    if pu.size == 0:
        return m
    # the slice of block v with y in [lo_y, hi_y]: searchsorted on (block, y) keys, which are in
    # lexicographic order (blocks one after another, y sorted in each); numpy orders complex
    # numbers that way (real part, then imaginary), the block number and y both exact
    key = _lex(np.repeat(np.arange(full.size, dtype=np.float64), e_full - s_full), xy[:, 1])
    r0 = np.searchsorted(key, _lex(pv.astype(np.float64), w_lo[pu, 1]), side="left")
    r1 = np.searchsorted(key, _lex(pv.astype(np.float64), w_hi[pu, 1]), side="right")
    # the candidates: every point of each pair's slice inside the area's x window, area by area
    n = np.maximum(r1 - r0, 0)
    pt = np.repeat(r0 - np.concatenate(([0], np.cumsum(n)[:-1])), n) + np.arange(int(n.sum()))
    ap = np.repeat(pu, n)
    x = xy[pt, 0]
    ok = (x >= w_lo[ap, 0]) & (x <= w_hi[ap, 0])
    pt, ap = pt[ok], ap[ok]
    cut = np.searchsorted(ap, np.arange(near.size + 1)).tolist()
    for k in range(near.size):
        if cut[k + 1] == cut[k]:
            continue
        a = areas[int(near[k])]
        if a.empty:
            continue
        idx = pt[cut[k]:cut[k + 1]]
        idx = idx[~m[idx]]  # not yet inside an earlier area
        if idx.size:
            m[idx] = hbar_rows(xy[idx], a.a_l, a.b_l) <= tol_m[idx]
    return m
