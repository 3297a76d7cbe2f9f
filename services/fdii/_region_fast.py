"""Batched primitives of the unsafe region (Theorem 1) that give the per-call results bit for bit.

Each function here is the same values as a loop of services.perception.geometry /
services.fdii.scan_match calls, computed with fewer numpy calls:

- ``hbar_rows``: hbar(s) = max_l h_l(s), h_l(s) = a_l . s + b_l, from the same matrix product
  (one BLAS gemm: a row's h_l are the same floats whatever other rows (>= 1) share the batch;
  a single row goes through a gemv, which may round differently, hence ``hbar_gemm``), the
  exact max taken along contiguous memory (max is exact: any order gives the same value).
- ``hbar_gemm``: hbar_rows of rows taken out of a larger batch (one row evaluated as two).
- ``inside_any_blocks``: scan_match.inside_any (P cap (cup_m U_jm) with tolerance) for points
  stored as blocks sorted by y (the cells of each victim area a, row by row).
- ``clip_many``: [clip_by_halfplanes(job) for job in jobs], every Sutherland-Hodgman step
  of all clips in lockstep, with finished clips set aside.
"""

from __future__ import annotations

import numpy as np

import services.perception.geometry as _geometry
from services.perception.geometry import _NO_CUT_M, AREA_EPS_M2, EMPTY, clip_by_halfplanes, hbar, polygon_area
from services.perception.occupied_area import Area


def hbar_rows(points_xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """geometry.hbar(points_xy, a, b), the same floats: h = s a^T + b (the same gemm), and
    max_l h_l along a contiguous transposed array (numpy's row-wise max over a few
    columns is several times slower than the column-wise one); the transposition and the
    + b_l are one pass (the same IEEE sums, written to the transposed layout). One row (a
    gemv) or one plane: geometry.hbar itself."""
    if points_xy.shape[0] < 2 or a.shape[0] < 2:
        return hbar(points_xy, a, b)
    h = points_xy @ a.T
    t = np.empty((h.shape[1], h.shape[0]))
    np.add(h.T, b[:, None], out=t)
    return t.max(axis=0)


def hbar_gemm(points_xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """hbar_rows of rows taken from a larger batch: a single row is evaluated as two (itself
    twice), so its h_l come from the gemm the whole batch would use, not a gemv."""
    if points_xy.shape[0] == 1 and a.shape[0] >= 2:
        return hbar_rows(np.concatenate((points_xy, points_xy)), a, b)[:1]
    return hbar_rows(points_xy, a, b)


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


def clip_many(jobs: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]]) -> list[np.ndarray]:
    """[clip_by_halfplanes(s, a, b, h) for (s, a, b, h) in jobs]: the same polygons, bit for bit.

    The lockstep of the clips a cap U_jm, a cap hull of Theorem 1 of a whole frame: every
    Sutherland-Hodgman step of all clips at once, geometry._clip_py's rule on all vertices
    with the same float operations -- vertex i kept if d_i = a0 x_i + a1 y_i + b <= 0, the
    crossing x_i + t (x_{i+1} - x_i), t = d_i / (d_i - d_{i+1}), listed right after it --
    so the vertices are the same; the clips are ordered by how many half-planes cut
    them: the clips still running at step k are then a prefix of the order, so a finished
    clip's vertices are set aside by cutting off the tail, and a step only touches running
    clips (no mask of finished ones). The tests before clipping are clip_by_halfplanes's:
    every vertex outside one edge (min_l over the vertices of h_l > 0): empty; the edges
    that may cut (max over the vertices of h_l > -1e-9 m); none: s itself unless its area
    is below AREA_EPS_M2 (polygon_area); the final area test is _area_py's sequential
    shoelace sum (a cumulative sum along each row).
    """
    if len(jobs) < _geometry._MANY_MIN:  # below it one by one (read here: tests lower it)
        return [clip_by_halfplanes(*job) for job in jobs]
    out: list[np.ndarray] = [EMPTY] * len(jobs)
    idx = [j for j, job in enumerate(jobs) if job[1].shape[0]]
    if not idx:
        return out
    n_j = len(idx)
    n = np.array([jobs[j][0].shape[0] for j in idx], dtype=np.int64)
    m = np.array([jobs[j][1].shape[0] for j in idx], dtype=np.int64)
    m_max = int(m.max())
    # min and max over the vertices of every h_l of every job: each job's h^T flattened, one
    # segment per (job, plane) (exact minima and maxima), laid out (job, plane) padded to m_max
    hts = []
    for j in idx:
        s, a, b, h = jobs[j]
        hts.append((s @ a.T + b[None, :] if h is None else h).T.ravel())
    seg = np.repeat(n, m)  # every (job, plane) segment's length
    seg_start = np.cumsum(seg) - seg
    flat = np.concatenate(hts)
    plane_ok = np.arange(m_max)[None, :] < m[:, None]
    h_min = np.zeros((n_j, m_max))
    h_max = np.zeros((n_j, m_max))
    h_min[plane_ok] = np.minimum.reduceat(flat, seg_start)
    h_max[plane_ok] = np.maximum.reduceat(flat, seg_start)
    ab = np.zeros((n_j, m_max, 3))
    ab[plane_ok, :2] = np.concatenate([jobs[j][1] for j in idx])
    ab[plane_ok, 2] = np.concatenate([jobs[j][2] for j in idx])
    empty = ((h_min > 0) & plane_ok).any(axis=1)
    cut = (h_max > -_NO_CUT_M) & plane_ok
    k_all = cut.sum(axis=1)
    for r in np.nonzero(~empty & (k_all == 0))[0].tolist():
        s = jobs[idx[r]][0]
        out[idx[r]] = s if polygon_area(s) > AREA_EPS_M2 else EMPTY
    run = np.nonzero(~empty & (k_all > 0))[0]
    if run.size == 0:
        return out
    run = run[np.argsort(-k_all[run], kind="stable")]  # most cutting planes first
    k_r = k_all[run]
    cut = cut[run]
    planes = np.zeros((run.size, int(k_r[0]), 3))
    rr, cc = np.nonzero(cut)
    planes[rr, np.cumsum(cut, axis=1)[rr, cc] - 1] = ab[run[rr], cc]
    cnt = n[run]
    v = np.concatenate([jobs[idx[r]][0] for r in run.tolist()])
    x, y = v[:, 0].copy(), v[:, 1].copy()
    g = np.repeat(np.arange(run.size), cnt)
    # live[k]: how many clips (a prefix) are still cut at step k
    live = np.searchsorted(-k_r, -np.arange(int(k_r[0])), side="left").tolist()
    done: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for k, n_live in enumerate(live):
        if n_live < cnt.size:  # the clips with k_r <= k are finished: set their vertices aside
            v_live = int(np.searchsorted(g, n_live))
            done.append((x[v_live:], y[v_live:], g[v_live:]))
            x, y, g, cnt = x[:v_live], y[:v_live], g[:v_live], cnt[:n_live]
        if x.size == 0:
            break
        pk = planes[g, k]
        d = x * pk[:, 0] + y * pk[:, 1] + pk[:, 2]
        ins = d <= 0
        starts = np.cumsum(cnt) - cnt
        nxt = np.arange(1, x.size + 1)
        full = cnt > 0
        nxt[(starts + cnt - 1)[full]] = starts[full]
        dn = d[nxt]
        cross = ins != ins[nxt]
        t = np.zeros_like(d)
        np.divide(d, d - dn, out=t, where=cross)
        # per vertex: the vertex if inside, then the crossing on edge (i, i+1) if any
        keep = _interleave(ins, cross)
        x = _interleave(x, x + t * (x[nxt] - x))[keep]
        y = _interleave(y, y + t * (y[nxt] - y))[keep]
        g = _interleave(g, g)[keep]
        cnt = np.bincount(g, minlength=cnt.size)
    done.append((x, y, g))
    x = np.concatenate([dx for dx, _, _ in reversed(done)])
    y = np.concatenate([dy for _, dy, _ in reversed(done)])
    g = np.concatenate([dg for _, _, dg in reversed(done)])
    cnt = np.bincount(g, minlength=run.size)
    # _area_py: acc += x_i y_{i+1} - y_i x_{i+1}, i = 0 .. n-1 in order, per row of a padded array
    starts = np.cumsum(cnt) - cnt
    nxt = np.arange(1, x.size + 1)
    full = cnt > 0
    nxt[(starts + cnt - 1)[full]] = starts[full]
    term = np.zeros((run.size, int(cnt.max()) if x.size else 1))
    term[g, np.arange(x.size) - starts[g]] = x * y[nxt] - y * x[nxt]
    area = 0.5 * np.abs(np.cumsum(term, axis=1)[:, -1])
    res = np.stack([x, y], axis=1)
    for r in np.nonzero((cnt >= 3) & (area > AREA_EPS_M2))[0].tolist():
        out[idx[int(run[r])]] = res[starts[r]:starts[r] + cnt[r]]
    return out


def _interleave(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """[p_0, q_0, p_1, q_1, ...] of two equally long 1-D arrays."""
    out = np.empty(2 * p.size, dtype=p.dtype)
    out[0::2] = p
    out[1::2] = q
    return out
