"""Planar convex geometry for occupied areas U_jk and the unsafe region (paper section 4).

All polygons are (n, 2) float64 arrays of vertices in counter-clockwise order. The paper's
half-plane form of a convex polygon is h_l(s) = a_l . s + b_l <= 0 for every edge l
(inside), with unit outward normals a_l, so hbar(s) = max_l h_l(s) is the signed distance
bound used by the controller (>= 0 outside).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

try:  # scipy's qhull wrapper, without ConvexHull's simplices, equations, volume and area
    from scipy.spatial._qhull import _Qhull
except ImportError:  # pragma: no cover - a scipy without the private wrapper
    _Qhull = None

EMPTY = np.zeros((0, 2), dtype=np.float64)
#: Polygons below this area [m^2] count as empty (numerical slivers of a clip).
AREA_EPS_M2 = 1e-9


def _nxt(x: np.ndarray) -> np.ndarray:
    """x shifted by one (element i is x[i + 1], cyclic); cheaper than np.roll."""
    return np.concatenate((x[1:], x[:1]))


def _prv(x: np.ndarray) -> np.ndarray:
    """x shifted back by one (element i is x[i - 1], cyclic)."""
    return np.concatenate((x[-1:], x[:-1]))



def _monotone_chain(pts: np.ndarray) -> np.ndarray:
    """Convex hull of a small point set (Andrew's monotone chain), CCW, no duplicates.

    Runs on Python floats (no numpy scalar overhead); points sorted by (x, y) as np.unique does.
    """
    q = sorted(pts.tolist())
    if len(q) > 1:
        q = [q[0]] + [b for a, b in zip(q, q[1:]) if a != b]
    if len(q) <= 2:
        return np.array(q, dtype=np.float64).reshape(-1, 2)
    return np.array(_chain(q), dtype=np.float64)


def _half_chain(q) -> list:  # noqa: ANN001
    """One monotone chain over (x, y)-sorted points (the lower hull; reversed input: the upper).

    A point is popped while the turn (o, a, p) is not strictly left:
    (a - o) x (p - o) = (ax - ox)(py - oy) - (ay - oy)(px - ox) <= 0.
    """
    h: list = []
    n = 0
    ax = ay = 0.0  # h[-1] while n >= 1 (kept in locals: the same tests, fewer list reads)
    for p in q:
        x, y = p
        while n >= 2:
            ox, oy = h[-2]
            if (ax - ox) * (y - oy) - (ay - oy) * (x - ox) <= 0:
                h.pop()
                n -= 1
                ax, ay = ox, oy
            else:
                break
        h.append(p)
        n += 1
        ax, ay = x, y
    return h


def _chain(q: list) -> list:
    """Monotone chain on (x, y)-sorted distinct Python points: the CCW hull vertices."""
    return _half_chain(q)[:-1] + _half_chain(reversed(q))[:-1]


_AT_DIRS = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [-1.0, 1.0], [-1.0, 0.0], [-1.0, -1.0], [0.0, -1.0],
                     [1.0, -1.0]])


def _hull_candidates(pts: np.ndarray) -> np.ndarray:
    """Akl-Toussaint filter: drop points strictly inside the polygon of the 8 directional extremes.

    Every hull vertex survives (a point strictly inside a polygon of input points is never one).
    """
    # the extremes in index order (np.unique's sorted indices; a set of <= 8 ints is cheaper)
    ext = pts[sorted(set((pts @ _AT_DIRS.T).argmax(axis=0).tolist()))]
    if ext.shape[0] < 3:
        return pts
    e = _nxt(ext) - ext
    # every point against every (<= 8) edge at once: the same cross products as edge by edge,
    # e_x (p_y - v_y) - e_y (p_x - v_x), the subtraction done in place
    cross = e[:, 0] * (pts[:, 1, None] - ext[:, 1])
    cross -= e[:, 1] * (pts[:, 0, None] - ext[:, 0])
    keep = (cross <= 1e-9).any(axis=1)
    return pts if keep.all() else pts[keep]


def convex_hull(points_xy: np.ndarray) -> np.ndarray:
    """Convex hull (CCW vertices) of planar points; degenerate sets give 1 or 2 vertices."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return EMPTY
    if pts.shape[0] > 64:
        pts = _hull_candidates(pts)
    return _hull_of_candidates(pts)


def _hull_of_candidates(pts: np.ndarray) -> np.ndarray:
    """convex_hull's last step on its (filtered) candidates ``pts`` (>= 1 point): the
    monotone chain for a few, else qhull (which returns 2-D hulls counter-clockwise)."""
    if pts.shape[0] <= 64:
        return _monotone_chain(pts)
    try:
        vertices = _qhull_vertices(pts)
    except QhullError:  # collinear or coincident points
        return _monotone_chain(pts)
    return pts[vertices]


def _hull_candidates_segments(v: np.ndarray, starts: np.ndarray, counts: np.ndarray) -> list[np.ndarray]:
    """[_hull_candidates(v[s:s + n]) for s, n in zip(starts, counts)] (every count >= 1): the
    same candidate arrays, the Akl-Toussaint filter of all point sets in one pass.

    The 8 directional extremes: _hull_candidates takes argmax over the points of
    s . d_k, d_k in {0, +-1}^2 (one matrix product). Each such product is x, y, x + y, y - x
    or a negation of one, rounded once whatever the order of the two exact terms (a BLAS
    FMA included; fl(-x - y) = -fl(x + y), fl(x - y) = -fl(y - x)), so the same floats are
    built here elementwise and each set's first maximum per direction taken by reduceat.
    The extremes in index order, their edges e = ext_{i+1} - ext_i and the cross products
    e_x (p_y - v_y) - e_y (p_x - v_x) are the same elementwise floats; a set's edge list is
    padded (to 8) with its first edge, which changes no any()."""
    n = v.shape[0]
    x, y = v[:, 0], v[:, 1]
    # the 8 columns of _AT_DIRS in order: x, x + y, y, y - x, -x, -(x + y), -y, x - y
    dots = np.empty((n, 8))
    dots[:, 0] = x
    np.add(x, y, out=dots[:, 1])
    dots[:, 2] = y
    np.subtract(y, x, out=dots[:, 3])
    np.negative(dots[:, :4], out=dots[:, 4:])
    # each set's first maximum per column (np.argmax's), all sets at once
    top = np.repeat(np.maximum.reduceat(dots, starts, axis=0), counts, axis=0)
    ext = np.minimum.reduceat(np.where(dots == top, np.arange(n)[:, None], n), starts, axis=0)
    ext.sort(axis=1)
    new = np.ones(ext.shape, dtype=bool)
    new[:, 1:] = ext[:, 1:] != ext[:, :-1]
    n_ext = new.sum(axis=1)
    # the distinct extremes of each set first (stable: their index order), its first repeated after
    rank = np.argsort(~new, axis=1, kind="stable")
    uniq = np.take_along_axis(ext, rank, axis=1)
    col = np.arange(8)[None, :]
    uniq = np.where(col < n_ext[:, None], uniq, uniq[:, :1])
    nxt = np.where(col + 1 < n_ext[:, None], np.roll(uniq, -1, axis=1), uniq[:, :1])
    # padding slots (col >= n_ext) repeat edge 0: vertex uniq[0], next uniq[1]
    pad = col >= n_ext[:, None]
    nxt = np.where(pad, uniq[:, 1:2], nxt)
    ev = v[uniq]  # (G, 8, 2) edge start vertices
    e = v[nxt] - ev
    cross = np.repeat(e[:, :, 0], counts, axis=0) * (y[:, None] - np.repeat(ev[:, :, 1], counts, axis=0))
    cross -= np.repeat(e[:, :, 1], counts, axis=0) * (x[:, None] - np.repeat(ev[:, :, 0], counts, axis=0))
    keep = (cross <= 1e-9).any(axis=1)
    small = (n_ext < 3).tolist()
    whole = np.logical_and.reduceat(keep, starts).tolist()
    out = []
    for j, (s0, n) in enumerate(zip(starts.tolist(), counts.tolist())):
        p = v[s0:s0 + n]
        out.append(p if small[j] or whole[j] else p[keep[s0:s0 + n]])
    return out


def convex_hull_many(point_sets: list[np.ndarray]) -> list[np.ndarray]:
    """[convex_hull(p) for p in point_sets]: the same hulls (vertices, order), the
    Akl-Toussaint filter of all sets above 64 points in one pass (_hull_candidates_segments)."""
    ps = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in point_sets]
    big = [i for i, p in enumerate(ps) if p.shape[0] > 64]
    cand = list(ps)
    if big:
        counts = np.array([ps[i].shape[0] for i in big], dtype=np.int64)
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        for i, c in zip(big, _hull_candidates_segments(np.concatenate([ps[i] for i in big]), starts, counts)):
            cand[i] = c
    return [EMPTY if c.shape[0] == 0 else _hull_of_candidates(c) for c in cand]


def _qhull_vertices(pts: np.ndarray) -> np.ndarray:
    """ConvexHull(pts).vertices (2-D: CCW): the same qhull run (options "i", required "Qt",
    triangulated) and the same extremes, without the facet arrays, volume and area
    ConvexHull also builds. Raises QhullError as ConvexHull does."""
    if _Qhull is None:
        return ConvexHull(pts).vertices
    qh = _Qhull(b"i", np.ascontiguousarray(pts, dtype=np.double), b"", required_options=b"Qt")
    try:
        qh.triangulate()
        return qh.get_extremes_2d()
    finally:
        qh.close()


def _private_qhull_works() -> bool:
    """One check at import that scipy's private wrapper still behaves as ConvexHull (its
    signature and methods are not a public API): any error or a different answer on a
    known point set turns the fast path off for good."""
    if _Qhull is None:
        return False
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(-1.0, 1.0, (80, 2)), [[2.0, 2.0], [-2.0, 2.0], [-2.0, -2.0], [2.0, -2.0]]])
    try:
        return bool(np.array_equal(_qhull_vertices(pts), ConvexHull(pts).vertices))
    except Exception:  # noqa: BLE001 - any failure of a private API means: do not use it
        return False


if not _private_qhull_works():
    _Qhull = None


def _octagon(radius_m: float) -> np.ndarray:
    """Octagon circumscribing the disc of ``radius_m`` (so a Minkowski sum with it covers the disc)."""
    ang = np.arange(8) * (math.pi / 4) + math.pi / 8
    r = radius_m / math.cos(math.pi / 8)
    return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


def _edge_angles(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(polygon rotated to start after the wrap of its edge angles, its non-decreasing edge angles)."""
    e = _nxt(poly) - poly
    ang = np.arctan2(e[:, 1], e[:, 0]) % (2 * math.pi)
    k = int(np.argmax(_prv(ang) - ang))  # the wrap from ~2 pi back to ~0
    # collinear runs may wobble by an ulp: keep the angles non-decreasing so the merge keeps order
    return np.concatenate((poly[k:], poly[:k])), np.maximum.accumulate(np.concatenate((ang[k:], ang[:k])))


def minkowski_sum(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """P (+) Q of two strictly convex CCW polygons by merging their edges by angle (O(n + m)).

    Vertices are P[i] + Q[j] (no accumulated rounding); collinear vertices are dropped.
    """
    p, ap = _edge_angles(p)
    q, aq = _edge_angles(q)
    order = np.argsort(np.concatenate([ap, aq]), kind="stable")
    from_p = np.concatenate([np.ones(ap.size, np.int64), np.zeros(aq.size, np.int64)])[order]
    ip = np.concatenate([[0], np.cumsum(from_p)[:-1]])
    iq = np.arange(order.size) - ip
    v = p[ip % p.shape[0]] + q[iq % q.shape[0]]
    e_in = v - _prv(v)
    e_out = _nxt(v) - v
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    keep = cross > 1e-12 * np.hypot(*e_in.T) * np.hypot(*e_out.T)
    return v[keep] if keep.sum() >= 3 else convex_hull(v)


def inflate(poly: np.ndarray, radius_m: float) -> np.ndarray:
    """Minkowski sum of a convex polygon with a circumscribed octagon of ``radius_m``.

    This is the paper's inflation of U_jk by zeta_h (h_l - ||a_l|| zeta_h <= 0 moves every
    edge out by zeta_h); using the octagon instead of mitred edges keeps sharp wedge tips
    from growing long spikes, and still contains every point within ``radius_m``.
    """
    poly = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if poly.shape[0] == 0 or radius_m <= 0:
        return poly
    if poly.shape[0] >= 3:
        return minkowski_sum(poly, _octagon(radius_m))
    return convex_hull((poly[:, None, :] + _octagon(radius_m)[None, :, :]).reshape(-1, 2))


def rings(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, next, previous) vertex indices of polygons stored one after another (cyclic per polygon)."""
    counts = np.asarray(counts, dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    ends = starts + counts - 1
    n = int(counts.sum())
    nxt = np.arange(1, n + 1)
    prv = np.arange(-1, n - 1)
    nxt[ends] = starts
    prv[starts] = ends
    return starts, nxt, prv


def _segment_first_argmax(v: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per segment (starting at ``starts``) the index of its first maximum, as np.argmax gives it."""
    g = np.repeat(np.arange(starts.size), np.diff(np.append(starts, v.size)))
    at_max = v == np.maximum.reduceat(v, starts)[g]
    return np.minimum.reduceat(np.where(at_max, np.arange(v.size), v.size), starts)


def _segment_running_max(v: np.ndarray, g: np.ndarray) -> np.ndarray:
    """np.maximum.accumulate within each segment (``g``: non-decreasing segment id per element).

    Exact: the running maximum of each element's rank in the sorted values, offset per segment.
    """
    n = v.size
    order = np.argsort(v, kind="stable")
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    run = np.maximum.accumulate(g.astype(np.int64) * n + rank) - g.astype(np.int64) * n
    return v[order][run]


def _edge_angles_many(p: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """_edge_angles of polygons stored one after another: each rotated to start after the wrap
    of its edge angles, and its non-decreasing edge angles (the same values)."""
    starts, nxt, prv = rings(counts)
    e = p[nxt] - p
    ang = np.arctan2(e[:, 1], e[:, 0]) % (2 * math.pi)
    k = _segment_first_argmax(ang[prv] - ang, starts) - starts
    g = np.repeat(np.arange(counts.size), counts)
    local = np.arange(p.shape[0]) - starts[g]
    rot = starts[g] + (local + k[g]) % counts[g]
    return p[rot], _segment_running_max(ang[rot], g)


_OCT_ANG = np.arange(8) * (math.pi / 4) + math.pi / 8
_OCT_COS, _OCT_SIN = np.cos(_OCT_ANG), np.sin(_OCT_ANG)


def minkowski_octagons(polys: list[np.ndarray], radii: np.ndarray) -> list[np.ndarray]:
    """minkowski_sum(P_g, _octagon(r_g)) of several polygons (>= 3 vertices each) at once.

    The same edge merge by angle on all of them stored one after another (a lexsort by
    polygon, angle and position is each polygon's stable argsort); the same vertices.
    """
    n_g = len(polys)
    cp = np.array([q.shape[0] for q in polys], dtype=np.int64)
    r = np.asarray(radii, dtype=np.float64) / math.cos(math.pi / 8)
    oct_ = np.stack([r[:, None] * _OCT_COS[None, :], r[:, None] * _OCT_SIN[None, :]], axis=2).reshape(-1, 2)
    cq = np.full(n_g, 8, dtype=np.int64)
    p, ap = _edge_angles_many(np.concatenate(polys), cp)
    q, aq = _edge_angles_many(oct_, cq)
    sp = np.concatenate(([0], np.cumsum(cp)[:-1]))
    cv = cp + 8
    sv, nxt, prv = rings(cv)
    g = np.repeat(np.arange(n_g), cv)
    local = np.arange(g.size) - sv[g]
    from_p = local < cp[g]
    # the merged angles in each polygon's order [its edges, the octagon's]
    ang = np.empty(g.size)
    ang[from_p] = ap
    ang[~from_p] = aq
    order = np.lexsort((local, ang, g))
    fp = from_p[order].astype(np.int64)
    ip = np.cumsum(fp) - fp - sp[g]
    iq = local - ip
    v = p[sp[g] + ip % cp[g]] + q[8 * g + iq % 8]
    e_in = v - v[prv]
    e_out = v[nxt] - v
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    keep = cross > 1e-12 * np.hypot(*e_in.T) * np.hypot(*e_out.T)
    out = []
    for j in range(n_g):
        s0, c = int(sv[j]), int(cv[j])
        k = keep[s0:s0 + c]
        vj = v[s0:s0 + c]
        out.append(vj[k] if k.sum() >= 3 else convex_hull(vj))
    return out


def inflate_many(polys: list[np.ndarray], radii: list[float]) -> list[np.ndarray]:
    """inflate(P_g, r_g) of several convex polygons (the same polygons; one batched Minkowski sum)."""
    ps = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polys]
    out = list(ps)
    big = []
    for i, (p, r) in enumerate(zip(ps, radii)):
        if p.shape[0] == 0 or r <= 0:
            continue
        if p.shape[0] >= 3:
            big.append(i)
        else:
            out[i] = inflate(p, r)
    if big:
        for i, v in zip(big, minkowski_octagons([ps[i] for i in big], np.array([radii[i] for i in big], float))):
            out[i] = v
    return out


def halfplanes_many(polys: list[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """halfplanes of several CCW convex polygons (the same values; one pass over all vertices)."""
    ps = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polys]
    out: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros((0, 2)), np.zeros(0))] * len(ps)
    idx = [i for i, p in enumerate(ps) if p.shape[0] >= 3]
    if not idx:
        return out
    counts = np.array([ps[i].shape[0] for i in idx], dtype=np.int64)
    starts, nxt, _ = rings(counts)
    p = np.concatenate([ps[i] for i in idx])
    e = p[nxt] - p
    n = np.empty_like(e)
    n[:, 0] = e[:, 1]
    n[:, 1] = -e[:, 0]
    norm = np.hypot(e[:, 0], e[:, 1])
    keep = norm > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        a = n / norm[:, None]
    b = -(a[:, 0] * p[:, 0] + a[:, 1] * p[:, 1])
    # which polygons keep every edge (one reduceat instead of an all() per polygon)
    whole = np.logical_and.reduceat(keep, starts).tolist()
    for i, s0, c, w in zip(idx, starts.tolist(), counts.tolist(), whole):
        e0 = s0 + c
        if w:
            out[i] = (a[s0:e0], b[s0:e0])
        else:
            k = keep[s0:e0]
            out[i] = (a[s0:e0][k], b[s0:e0][k])
    return out


def polygon_area(poly: np.ndarray) -> float:
    """Area |U| of a simple polygon [m^2] (shoelace; 0 for fewer than 3 vertices)."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(abs(np.dot(x, _nxt(y)) - np.dot(y, _nxt(x))))


def halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes (a_l, b_l) of a CCW convex polygon: a_l unit outward normals, a_l.s + b_l <= 0 inside."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 3:
        return np.zeros((0, 2)), np.zeros(0)
    e = _nxt(p) - p
    n = np.empty_like(e)
    n[:, 0] = e[:, 1]
    n[:, 1] = -e[:, 0]
    norm = np.hypot(e[:, 0], e[:, 1])
    keep = norm > 1e-12
    if keep.all():
        a = n / norm[:, None]
        b = -(a[:, 0] * p[:, 0] + a[:, 1] * p[:, 1])
        return a, b
    a = n[keep] / norm[keep, None]
    b = -(a[:, 0] * p[keep, 0] + a[:, 1] * p[keep, 1])
    return a, b


def hbar(points_xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """hbar(s) = max_l (a_l . s + b_l): <= 0 inside the convex polygon, >= 0 outside."""
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if a.shape[0] == 0:
        return np.full(pts.shape[0], np.inf)
    h = pts @ a.T
    if h.size > _ROW_MAX_CELLS:
        h += b[None, :]  # in place: the same sums, one temporary fewer
        return h.max(axis=1)
    # h_l + b_l written transposed, max_l down the columns: the same sums and the same (exact)
    # maxima; numpy's max along a short row is several times slower than across rows
    t = np.empty((h.shape[1], h.shape[0]))
    np.add(h.T, b[:, None], out=t)
    return t.max(axis=0)


#: hbar takes the row-wise max in place above this many h_l values (measured: the transposed
#: copy stops paying at about 7000 points x 20 planes).
_ROW_MAX_CELLS = 1 << 17


def points_in_convex(points_xy: np.ndarray, poly: np.ndarray, tol_m: float = 0.0) -> np.ndarray:
    """Vectorised point-in-convex-polygon test with an outward tolerance ``tol_m`` [m]."""
    a, b = halfplanes(poly)
    return hbar(points_xy, a, b) <= tol_m


def clip_halfplane(poly: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """Part of convex ``poly`` with a . s + b <= 0 (one Sutherland-Hodgman step, vectorised)."""
    if poly.shape[0] == 0:
        return EMPTY
    d = poly @ a + b
    inside = d <= 0
    if inside.all():
        return poly
    if not inside.any():
        return EMPTY
    nxt = _nxt(poly)
    dn = _nxt(d)
    cross = inside != (dn <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, d / (d - dn), 0.0)
    inter = poly + t[:, None] * (nxt - poly)
    # per vertex i: the vertex if inside, then the crossing on edge (i, i+1) if any
    out = np.stack([poly, inter], axis=1).reshape(-1, 2)[np.stack([inside, cross], axis=1).reshape(-1)]
    return out if out.shape[0] else EMPTY


#: Half-planes that leave every vertex of the subject this far inside cannot cut it [m].
_NO_CUT_M = 1e-9


def _clip_py(s: list, a0: float, a1: float, b: float) -> list:
    """clip_halfplane on a list of (x, y) Python floats (same formulas, no numpy per-call cost).

    Vertex i is kept if d_i = a . s_i + b <= 0; an edge (i, i+1) with d_i, d_{i+1} on
    either side gives the crossing s_i + t (s_{i+1} - s_i), t = d_i / (d_i - d_{i+1}),
    listed right after vertex i. With every vertex inside the result is ``s`` itself; with
    none, empty. A convex polygon has one run of kept vertices (two crossings): that case is
    assembled from slices, any other goes vertex by vertex (the same output either way).
    """
    ins = [x * a0 + y * a1 + b <= 0 for x, y in s]
    if all(ins):
        return s
    if not any(ins):
        return []
    n = len(s)
    if ins[0]:
        u = ins.index(False)  # first outside vertex: edge (u - 1, u) leaves
        v = ins.index(True, u) if True in ins[u:] else n  # edge (v - 1, v) enters
        if v == n or False not in ins[v:]:
            return s[:u] + [_cross(s, u - 1, n, a0, a1, b), _cross(s, v - 1, n, a0, a1, b)] + s[v:]
    else:
        k = ins.index(True)  # edge (k - 1, k) enters
        m = ins.index(False, k) if False in ins[k:] else n  # edge (m - 1, m) leaves
        if m == n or True not in ins[m:]:
            return [_cross(s, k - 1, n, a0, a1, b)] + s[k:m] + [_cross(s, m - 1, n, a0, a1, b)]
    out = []
    for i in range(n):
        if ins[i]:
            out.append(s[i])
        if ins[i] != ins[i + 1 if i + 1 < n else 0]:
            out.append(_cross(s, i, n, a0, a1, b))
    return out


def _cross(s: list, i: int, n: int, a0: float, a1: float, b: float) -> tuple:
    """Crossing of edge (i, i+1) with the line a . s + b = 0: s_i + t (s_{i+1} - s_i), t = d_i / (d_i - d_{i+1})."""
    x, y = s[i]
    u, w = s[i + 1 if i + 1 < n else 0]
    di = x * a0 + y * a1 + b
    t = di / (di - (u * a0 + w * a1 + b))
    return (x + t * (u - x), y + t * (w - y))


def _area_py(s: list) -> float:
    """Shoelace area of a list of (x, y) Python floats."""
    n = len(s)
    if n < 3:
        return 0.0
    acc = 0.0
    for (x0, y0), (x1, y1) in zip(s, s[1:] + s[:1]):
        acc += x0 * y1 - y0 * x1
    return 0.5 * abs(acc)


def clip_convex(subject: np.ndarray, clip: np.ndarray, clip_halfplanes: tuple[np.ndarray, np.ndarray] | None = None
                ) -> np.ndarray:
    """Exact intersection of two convex polygons (Sutherland-Hodgman); EMPTY if none.

    This is the exact U_Ak cap U_jm of Theorem 1 (the paper approximates it by the hull of
    the scan points inside it). Edges of ``clip`` that keep all of ``subject`` inside are
    skipped (the clipped polygon only shrinks, so they never cut it). ``clip_halfplanes``:
    the (a_l, b_l) of ``clip`` if already known. The clip steps run on Python floats.
    """
    s = np.asarray(subject, dtype=np.float64).reshape(-1, 2)
    if s.shape[0] < 3 or clip.shape[0] < 3 or not bbox_overlap(s, clip):
        return EMPTY
    a, b = halfplanes(clip) if clip_halfplanes is None else clip_halfplanes
    return clip_by_halfplanes(s, a, b)


def clip_by_halfplanes(s: np.ndarray, a: np.ndarray, b: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
    """clip_convex of convex ``s`` (>= 3 vertices) by the polygon with half-planes (a_l, b_l),
    once their bounding boxes are known to overlap. ``h``: s @ a.T + b if already computed."""
    if a.shape[0] == 0:
        return EMPTY
    if h is None:
        h = s @ a.T + b[None, :]
    if (h.min(axis=0) > 0).any():  # all of subject outside one edge: empty
        return EMPTY
    cuts = np.nonzero(h.max(axis=0) > -_NO_CUT_M)[0]
    if cuts.size == 0:
        return s if polygon_area(s) > AREA_EPS_M2 else EMPTY
    q = s.tolist()
    for a0, a1, bl in zip(a[cuts, 0].tolist(), a[cuts, 1].tolist(), b[cuts].tolist()):
        q = _clip_py(q, a0, a1, bl)
        if not q:
            return EMPTY
    return np.array(q, dtype=np.float64) if _area_py(q) > AREA_EPS_M2 else EMPTY


def subtract_convex(subject: np.ndarray, hole: np.ndarray,
                    hole_halfplanes: tuple[np.ndarray, np.ndarray] | None = None) -> list[np.ndarray]:
    """Convex pieces covering ``subject`` minus convex ``hole`` (one piece per hole edge).

    Piece l is subject cap {outside edge l} cap {inside edges 0..l-1}; their union is exactly
    subject \\ hole (up to the shared boundaries). Edges with all of ``subject`` inside give
    no piece and leave the rest as it is, so they are skipped. ``hole_halfplanes``: the
    (a_l, b_l) of ``hole`` if already known.
    """
    s = np.asarray(subject, dtype=np.float64).reshape(-1, 2)
    if s.shape[0] < 3:
        return []
    if hole.shape[0] < 3 or not bbox_overlap(s, hole):
        return [s]
    a, b = halfplanes(hole) if hole_halfplanes is None else hole_halfplanes
    pieces: list[np.ndarray] = []
    cuts = np.nonzero((s @ a.T + b[None, :]).max(axis=0) > -_NO_CUT_M)[0]
    if cuts.size == 0:
        return pieces
    rest = s.tolist()
    for a0, a1, bl in zip(a[cuts, 0].tolist(), a[cuts, 1].tolist(), b[cuts].tolist()):
        out = _clip_py(rest, -a0, -a1, -bl)
        if len(out) >= 3 and _area_py(out) > AREA_EPS_M2:
            pieces.append(np.array(out, dtype=np.float64))
        rest = _clip_py(rest, a0, a1, bl)
        if len(rest) < 3:
            break
    return pieces


def boundary_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point p to the boundary segments of a polygon (also when p is inside)."""
    a = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    ab = np.roll(a, -1, axis=0) - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    q = a + t[:, None] * ab
    return float(np.min(np.hypot(q[:, 0] - p[0], q[:, 1] - p[1])))


def point_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point p to a convex polygon: 0 inside, else boundary_distance."""
    a, b = halfplanes(poly)
    if a.shape[0] and float((a @ p + b).max()) <= 0.0:
        return 0.0
    return boundary_distance(p, poly)


def bbox_overlap(p: np.ndarray, q: np.ndarray, margin_m: float = 0.0) -> bool:
    """Axis-aligned bounding boxes of two polygons overlap (cheap pre-test)."""
    (plx, ply), (phx, phy) = p.min(axis=0).tolist(), p.max(axis=0).tolist()
    (qlx, qly), (qhx, qhy) = q.min(axis=0).tolist(), q.max(axis=0).tolist()
    return (plx <= qhx + margin_m) and (qlx <= phx + margin_m) and (ply <= qhy + margin_m) and (qly <= phy + margin_m)


def regular_polygon(center_xy: np.ndarray, radius_m: float, n: int = 24, outer: bool = False) -> np.ndarray:
    """Regular n-gon around a disc: inscribed (inside the disc) or, if ``outer``, circumscribed."""
    ang = np.arange(n) * (2 * math.pi / n)
    r = radius_m / math.cos(math.pi / n) if outer else radius_m
    c = np.asarray(center_xy, dtype=np.float64).reshape(2)
    return np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)], axis=1)


def oriented_rectangle(center_xy: np.ndarray, length_m: float, width_m: float, yaw_rad: float) -> np.ndarray:
    """CCW corners (4, 2) of a rectangle of ``length_m`` along ``yaw_rad`` and ``width_m`` across."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    hl, hw = 0.5 * length_m, 0.5 * width_m
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    local = local[[2, 3, 0, 1]]  # start bottom-left: CCW order
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.asarray(center_xy, dtype=np.float64).reshape(1, 2)


def sample_polygon(poly: np.ndarray, spacing_m: float, max_samples: int = 600) -> np.ndarray:
    """Grid samples inside a convex polygon plus its vertices and edge midpoints.

    The spacing grows if the polygon is large so at most about ``max_samples`` come out.
    """
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] < 3:
        return p
    area = polygon_area(p)
    step = max(spacing_m, math.sqrt(area / max_samples)) if area > 0 else spacing_m
    lo, hi = p.min(axis=0), p.max(axis=0)
    xs = np.arange(lo[0] + 0.5 * step, hi[0], step)
    ys = np.arange(lo[1] + 0.5 * step, hi[1], step)
    grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    if grid.shape[0]:
        grid = grid[points_in_convex(grid, p, 0.0)]
    mids = 0.5 * (p + np.roll(p, -1, axis=0))
    # pull the boundary samples a hair inside so a shared edge does not count as outside
    c = p.mean(axis=0)
    edge = np.concatenate([p, mids]) * (1 - 1e-6) + c * 1e-6
    return np.concatenate([edge, grid])


def _ring_next(counts: np.ndarray, n: int) -> np.ndarray:
    """Index of the next vertex (cyclic per polygon) of ``n`` vertices of polygons stored one
    after another with ``counts`` vertices each."""
    starts = np.cumsum(counts) - counts
    nxt = np.arange(1, n + 1)
    full = counts > 0
    nxt[(starts + counts - 1)[full]] = starts[full]
    return nxt


#: Below this many clips services.fdii._region_fast.clip_many clips one by one (the lockstep's fixed cost).
_MANY_MIN = 16


def convex_hulls(polys: list[np.ndarray]) -> list[np.ndarray]:
    """[convex_hull(p) for p in polys] (the same arrays) for polygons that are mostly convex
    already (e.g. the pieces of the unsafe region, clipped convex polygons).

    A polygon of 3 .. 64 vertices whose every consecutive turn is a robust left turn, i.e.
    (a - o) x (p - o) >= 1e-12 D^2 (D its bounding-box extent: far above the <= 7e-16 D^2
    rounding of that product), turning once around (total turn below 3 pi: no star), has its
    vertices in strictly convex CCW position. In a convex polygon the smallest triangle of
    three vertices is one of three consecutive vertices, so every turn test of the monotone
    chain has the sign of the exact one: its hull is all the vertices, CCW from the
    lexicographically smallest, i.e. the polygon rotated to start there (the same floats).
    All polygons are checked in one pass; the others go through convex_hull.
    """
    ps = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polys]
    out: list[np.ndarray | None] = [None] * len(ps)
    idx = [i for i, p in enumerate(ps) if 3 <= p.shape[0] <= 64]
    if idx:
        counts = np.array([ps[i].shape[0] for i in idx], dtype=np.int64)
        starts, nxt, prv = rings(counts)
        v = np.concatenate([ps[i] for i in idx])
        g = np.repeat(np.arange(len(idx)), counts)
        o, p = v[prv], v[nxt]
        turn = (v[:, 0] - o[:, 0]) * (p[:, 1] - o[:, 1]) - (v[:, 1] - o[:, 1]) * (p[:, 0] - o[:, 0])
        ext = np.maximum.reduceat(v, starts, axis=0) - np.minimum.reduceat(v, starts, axis=0)
        d2 = ext.max(axis=1) ** 2
        e = p - v
        ang = np.arctan2(e[:, 1], e[:, 0])
        total = np.add.reduceat((ang[nxt] - ang) % (2 * math.pi), starts)
        robust = np.logical_and.reduceat(turn >= 1e-12 * d2[g], starts) & (total < 3 * math.pi) & (d2 > 0)
        first = np.lexsort((v[:, 1], v[:, 0], g))[starts]  # each polygon's lexicographic minimum
        for j, i in enumerate(idx):
            if robust[j]:
                k = int(first[j] - starts[j])
                out[i] = np.concatenate((ps[i][k:], ps[i][:k]))
    return [convex_hull(p) if h is None else h for p, h in zip(ps, out)]
