"""The batched / pure-Python fast paths of the polygon geometry give the reference results bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.perception.geometry import (_chain, _clip_py, clip_halfplane, convex_hull, halfplanes,
                                          halfplanes_many, inflate, inflate_many)
from services.perception.simplify import simplify_outer, simplify_outer_many


def _ref_chain(q: list) -> list:
    """The original monotone chain (reference)."""
    lower: list = []
    for x, y in q:
        while len(lower) >= 2 and ((lower[-1][0] - lower[-2][0]) * (y - lower[-2][1])
                                   - (lower[-1][1] - lower[-2][1]) * (x - lower[-2][0])) <= 0:
            lower.pop()
        lower.append((x, y))
    upper: list = []
    for x, y in reversed(q):
        while len(upper) >= 2 and ((upper[-1][0] - upper[-2][0]) * (y - upper[-2][1])
                                   - (upper[-1][1] - upper[-2][1]) * (x - upper[-2][0])) <= 0:
            upper.pop()
        upper.append((x, y))
    return lower[:-1] + upper[:-1]


def _ref_clip(s: list, a0: float, a1: float, b: float) -> list:
    """The original vertex-by-vertex Sutherland-Hodgman step (reference)."""
    d = [x * a0 + y * a1 + b for x, y in s]
    n = len(s)
    out = []
    for i in range(n):
        di = d[i]
        j = i + 1 if i + 1 < n else 0
        dn = d[j]
        if di <= 0:
            out.append(tuple(s[i]))
        if (di <= 0) != (dn <= 0):
            t = di / (di - dn)
            x, y = s[i]
            out.append((x + t * (s[j][0] - x), y + t * (s[j][1] - y)))
    return out


def _blob(rng: np.random.Generator, n: int) -> np.ndarray:
    """n points near an ellipse (hulls with many vertices, some nearly collinear), or a grid."""
    kind = rng.integers(0, 3)
    if kind == 0:
        ang = rng.uniform(0, 2 * np.pi, n)
        r = 1 + rng.uniform(0, 0.02, n) * rng.choice([0, 1, 10])
        p = np.stack([np.cos(ang) * r, np.sin(ang) * r], axis=1)
    elif kind == 1:
        p = rng.normal(size=(n, 2))
    else:
        p = (rng.integers(0, 6, size=(n, 2)) + 0.5) * 0.25
    return p * rng.uniform(0.01, 5, 2) + rng.uniform(-100, 100, 2)


seeds = st.integers(0, 2**32 - 1)


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(1, 90))
def test_chain_matches_reference(seed: int, n: int) -> None:
    q = sorted(_blob(np.random.default_rng(seed), n).tolist())
    q = [q[0]] + [b for a, b in zip(q, q[1:]) if a != b]
    assert [tuple(v) for v in _chain(q)] == _ref_chain(q)


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(3, 40), st.floats(0, 2 * np.pi), st.floats(-1.2, 1.2))
def test_clip_matches_reference(seed: int, n: int, theta: float, off: float) -> None:
    rng = np.random.default_rng(seed)
    poly = convex_hull(_blob(rng, n))
    if poly.shape[0] < 3:
        return
    a0, a1 = float(np.cos(theta)), float(np.sin(theta))
    c = poly.mean(axis=0)
    ext = float(np.ptp(poly, axis=0).max())
    b = float(-(a0 * c[0] + a1 * c[1]) + off * ext)
    s = poly.tolist()
    got = [tuple(v) for v in _clip_py(s, a0, a1, b)]
    assert got == _ref_clip(s, a0, a1, b)
    # and the same polygon as the vectorised clip (up to its matrix-product rounding)
    ref = clip_halfplane(poly, np.array([a0, a1]), b)
    assert len(got) == ref.shape[0] or abs(float(np.min(np.abs(poly @ [a0, a1] + b)))) < 1e-9


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 15), st.sampled_from([(0.01, 12, 6), (0.05, 3, 12), (0.001, 12, 6), (0.2, 3, 2)]))
def test_simplify_outer_many_is_simplify_outer(seed: int, n_polys: int, params: tuple) -> None:
    rng = np.random.default_rng(seed)
    hulls = [convex_hull(_blob(rng, int(rng.integers(1, 160)))) for _ in range(n_polys)]
    for h, got in zip(hulls, simplify_outer_many(hulls, *params)):
        ref = simplify_outer(h, *params)
        assert got.shape == ref.shape and np.array_equal(got, ref)


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 15))
def test_inflate_and_halfplanes_many(seed: int, n_polys: int) -> None:
    rng = np.random.default_rng(seed)
    polys = [simplify_outer(convex_hull(_blob(rng, int(rng.integers(1, 60)))), 0.01, 12, 6)
             for _ in range(n_polys)]
    radii = [float(r) for r in rng.uniform(-0.1, 1.0, n_polys) * rng.choice([1.0, 1e-3])]
    inflated = inflate_many(polys, radii)
    for p, r, got in zip(polys, radii, inflated):
        ref = inflate(p, r)
        assert got.shape == ref.shape and np.array_equal(got, ref)
    for p, (a, b) in zip(inflated, halfplanes_many(inflated)):
        ra, rb = halfplanes(p)
        assert a.shape == ra.shape and np.array_equal(a, ra) and np.array_equal(b, rb)


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(1, 400), st.integers(0, 2))
def test_components_match_scipy(seed: int, m: int, kind: int) -> None:
    """cluster._components labels as scipy's connected_components (order of smallest node)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from services.perception.cluster import _components

    rng = np.random.default_rng(seed)
    if kind == 0:
        e = int(rng.integers(0, 2 * m))
        r, c = rng.integers(0, m, e), rng.integers(0, m, e)
    else:  # a long path (worst case for the propagation), nodes shuffled
        perm = rng.permutation(m)
        r, c = perm[:-1], perm[1:]
    k, lab = connected_components(coo_matrix((np.ones(r.size, np.int8), (r, c)), shape=(m, m)), directed=False)
    k2, lab2 = _components(m, r, c)
    assert k == k2 and np.array_equal(lab, lab2) and lab.dtype == lab2.dtype


def _ref_hull_candidates(pts: np.ndarray) -> np.ndarray:
    """The original Akl-Toussaint filter (reference)."""
    from services.perception.geometry import _AT_DIRS, _nxt

    proj = pts @ _AT_DIRS.T
    ext = pts[np.unique(proj.argmax(axis=0))]
    if ext.shape[0] < 3:
        return pts
    e = _nxt(ext) - ext
    cross = e[None, :, 0] * (pts[:, 1, None] - ext[None, :, 1]) - e[None, :, 1] * (pts[:, 0, None] - ext[None, :, 0])
    return pts[(cross <= 1e-9).any(axis=1)]


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(3, 400))
def test_hull_candidates_match_reference(seed: int, n: int) -> None:
    """_hull_candidates keeps the same points, in the same order, as the original filter."""
    from services.perception.geometry import _hull_candidates

    p = _blob(np.random.default_rng(seed), n)
    assert np.array_equal(_hull_candidates(p), _ref_hull_candidates(p))


def test_a_broken_private_qhull_is_switched_off(monkeypatch) -> None:
    """scipy's private wrapper is probed at import: one that raises (a changed signature)
    or answers differently is not used, and convex_hull falls back to ConvexHull."""
    import services.perception.geometry as g

    class Broken:
        def __init__(self, *args, **kwargs):
            raise TypeError("changed signature")

    monkeypatch.setattr(g, "_Qhull", Broken)
    assert not g._private_qhull_works()
    monkeypatch.setattr(g, "_Qhull", None)
    from scipy.spatial import ConvexHull

    p = _blob(np.random.default_rng(3), 2000)
    cand = g._hull_candidates(p)
    assert cand.shape[0] > 64                                  # the qhull branch is the one taken
    assert np.array_equal(g.convex_hull(p), cand[ConvexHull(cand).vertices])


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(3, 400))
def test_qhull_vertices_match_convexhull(seed: int, n: int) -> None:
    """_qhull_vertices: ConvexHull(pts).vertices (or the same QhullError)."""
    from scipy.spatial import ConvexHull, QhullError

    from services.perception.geometry import _qhull_vertices

    p = _blob(np.random.default_rng(seed), n)
    try:
        ref = ConvexHull(p).vertices
    except QhullError:
        ref = None
    try:
        got = _qhull_vertices(p)
    except QhullError:
        got = None
    assert (ref is None and got is None) or (ref is not None and got is not None and np.array_equal(ref, got))


def _ref_absorb(pts, box_idx, res_idx, sensor, sensor_xyz, config, columns):  # noqa: ANN001, ANN202
    """The original absorb_fragments (each U_Ak built on first need, one call each): reference."""
    from services.perception.geometry import points_in_convex
    from services.perception.occupied_area import occupied_area

    areas: dict = {}
    grown: set = set()
    b_lo = [pts[bi, :2].min(axis=0) for bi in box_idx]
    b_hi = [pts[bi, :2].max(axis=0) for bi in box_idx]
    left = []
    for c in res_idx:
        q = pts[c]
        lo, hi = q[:, :2].min(axis=0), q[:, :2].max(axis=0)
        for k, bi in enumerate(box_idx):
            if (b_lo[k] > hi + 3.0).any() or (b_hi[k] < lo - 3.0).any():
                continue
            if k not in areas:
                areas[k] = occupied_area(pts[bi], sensor_xyz, sensor, "self", "obstacle", k, config.k_sigma,
                                         columns=columns[bi])
            if points_in_convex(q[:, :2], areas[k].polygon_m, config.cluster_cell_m).all():
                box_idx[k] = np.concatenate([box_idx[k], c])
                b_lo[k], b_hi[k] = np.minimum(b_lo[k], lo), np.maximum(b_hi[k], hi)
                grown.add(k)
                break
        else:
            left.append(c)
    return left, {k: a for k, a in areas.items() if k not in grown}, grown


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(1, 5), st.integers(1, 8))
def test_absorb_fragments_batch_matches_reference(seed: int, n_box: int, n_res: int) -> None:
    """absorb_fragments with its areas built in one batch: the same boxes, residual clusters
    and (for every box the reference built) the same U_Ak; extra prebuilt areas are the
    boxes' own U_Ak as occupied_area gives them."""
    from services.perception.config import PerceptionConfig
    from services.perception.occupied_area import occupied_area
    from services.perception.pipeline import absorb_fragments
    from tests.perception.scenes import sensor as make_sensor

    rng = np.random.default_rng(seed)
    s = make_sensor()
    cfg = PerceptionConfig()
    xyz = np.array([0.0, 0.0, 1.8])
    chunks, cols, box_idx, res_idx, n = [], [], [], [], 0
    for k in range(n_box + n_res):
        m = int(rng.integers(3, 60))
        c = rng.uniform(-25, 25, 2)
        q = np.column_stack([c + rng.normal(scale=rng.uniform(0.2, 1.5), size=(m, 2)), rng.uniform(0.3, 2.0, m)])
        chunks.append(q)
        az = np.arctan2(q[:, 1] - xyz[1], q[:, 0] - xyz[0])
        col = np.round((az - s.azimuth_start_rad) / s.azimuth_step_rad).astype(np.int64) % s.columns
        cols.append(np.where(rng.random(m) < 0.1, -1, col))
        (box_idx if k < n_box else res_idx).append(np.arange(n, n + m))
        n += m
    pts, columns = np.concatenate(chunks), np.concatenate(cols).astype(np.int32)
    ref_boxes = [b.copy() for b in box_idx]
    ref_left, ref_built, ref_grown = _ref_absorb(pts, ref_boxes, list(res_idx), s, xyz, cfg, columns)
    built: dict = {}
    grown: set = set()
    left = absorb_fragments(pts, box_idx, list(res_idx), s, xyz, cfg, columns, built, grown)
    assert grown == ref_grown
    assert len(left) == len(ref_left) and all(np.array_equal(a, b) for a, b in zip(left, ref_left))
    assert all(np.array_equal(a, b) for a, b in zip(box_idx, ref_boxes))
    assert set(ref_built) <= set(built) and not set(built) & grown
    for k, a in built.items():
        r = ref_built.get(k) or occupied_area(pts[box_idx[k]], xyz, s, "self", "obstacle", k, cfg.k_sigma,
                                              columns=columns[box_idx[k]])
        assert np.array_equal(a.polygon_m, r.polygon_m) and np.array_equal(a.a_l, r.a_l)
        assert np.array_equal(a.b_l, r.b_l) and a.inflation_m == r.inflation_m


def _clip_jobs(rng: np.random.Generator, n_jobs: int) -> list:
    """Random clips of convex polygons: overlapping, nested, disjoint, identical, touching."""
    from services.perception.geometry import regular_polygon

    jobs = []
    for _ in range(n_jobs):
        kind = int(rng.integers(0, 5))
        s = convex_hull(rng.normal(size=(int(rng.integers(3, 25)), 2)) * rng.uniform(0.3, 3.0, 2))
        if kind == 0:
            c = convex_hull(rng.normal(size=(int(rng.integers(3, 25)), 2)) + rng.normal(size=2))
        elif kind == 1:
            c = s.copy()
        elif kind == 2:
            c = s * rng.uniform(0.2, 1.5) + rng.normal(size=2) * 0.01
        elif kind == 3:
            c = s + np.array([np.ptp(s[:, 0]), 0.0])  # touching along x
        else:
            c = regular_polygon(rng.normal(size=2), float(rng.uniform(0.1, 3.0)), int(rng.integers(3, 40)))
        if s.shape[0] < 3 or c.shape[0] < 3:
            continue
        a, b = halfplanes(c)
        jobs.append((s, a, b, None if rng.random() < 0.5 else s @ a.T + b[None, :]))
    return jobs


@settings(max_examples=120, deadline=None)
@given(seeds, st.integers(1, 150))
def test_clip_many_is_clip_by_halfplanes(seed: int, n_jobs: int) -> None:
    """The lockstep clips of a frame (services.fdii._region_fast.clip_many) == one
    clip_by_halfplanes each (below _MANY_MIN too)."""
    import services.perception.geometry as geo
    from services.fdii._region_fast import clip_many

    jobs = _clip_jobs(np.random.default_rng(seed), n_jobs)
    ref = [geo.clip_by_halfplanes(*j) for j in jobs]
    saved = geo._MANY_MIN
    try:
        geo._MANY_MIN = 0
        got = clip_many(jobs)
    finally:
        geo._MANY_MIN = saved
    assert len(got) == len(ref)
    for g, r in zip(got, ref):
        assert g.shape == r.shape and np.array_equal(g, r)


@settings(max_examples=60, deadline=None)
@given(seeds, st.integers(1, 4))
def test_occupied_areas_many_is_occupied_area(seed: int, n_sensors: int) -> None:
    """The occupied areas of several sensors' groups in one batch == one occupied_area call each."""
    from services.perception.occupied_area import occupied_area, occupied_areas_many
    from tests.perception.scenes import sensor as make_sensor

    rng = np.random.default_rng(seed)
    batches = []
    for j in range(n_sensors):
        s = make_sensor(noise_bound_m=float(rng.uniform(0.01, 0.1)))
        xyz = np.array([*rng.uniform(-10, 10, 2), float(rng.uniform(1.0, 2.5))])
        groups = []
        for k in range(int(rng.integers(0, 7))):
            m = int(rng.integers(0, 80))
            c = rng.uniform(-25, 25, 2)
            q = np.column_stack([c + rng.normal(scale=rng.uniform(0.05, 1.5), size=(m, 2)), rng.uniform(0.3, 2.0, m)])
            az = np.arctan2(q[:, 1] - xyz[1], q[:, 0] - xyz[0])
            col = np.round((az - s.azimuth_start_rad) / s.azimuth_step_rad).astype(np.int64) % s.columns
            groups.append((q, np.where(rng.random(m) < 0.1, -1, col).astype(np.int32), "obstacle", k))
        batches.append((groups, xyz, s, f"V{j}"))
    got = occupied_areas_many(batches, 3.0)
    for (groups, xyz, s, vid), areas in zip(batches, got):
        assert len(areas) == len(groups)
        for (q, col, tag, k), a in zip(groups, areas):
            r = occupied_area(q, xyz, s, vid, tag, k, 3.0, columns=col)
            assert np.array_equal(a.polygon_m, r.polygon_m) and np.array_equal(a.a_l, r.a_l)
            assert np.array_equal(a.b_l, r.b_l) and a.inflation_m == r.inflation_m and a.source_vehicle == vid


@settings(max_examples=80, deadline=None)
@given(seeds, st.integers(0, 400), st.floats(0.0, 0.6))
def test_body_point_mask_among_is_subset_mask(seed: int, n: int, tol: float) -> None:
    """body_point_mask(p, body, tol, among) == body_point_mask(p[among], body, tol) put back."""
    from proto.scan import BodySize, Pose
    from services.perception.bodies import KnownBody, body_point_mask

    rng = np.random.default_rng(seed)
    kb = KnownBody("B", Pose(float(rng.normal()), float(rng.normal()), 0.0, float(rng.uniform(-3, 3))),
                   BodySize(4.5, 1.8, 1.5))
    p = np.column_stack([rng.normal(size=(n, 2)) * 3, rng.uniform(0, 2.5, n)])
    among = rng.random(n) < 0.7
    ref = np.zeros(n, dtype=bool)
    ref[np.nonzero(among)[0]] = body_point_mask(p[among], kb, tol)
    assert np.array_equal(body_point_mask(p, kb, tol, among), ref)


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(1, 12))
def test_convex_hulls_is_convex_hull(seed: int, n_polys: int) -> None:
    """convex_hulls (robustly convex CCW polygons only rotated) == convex_hull of each: convex,
    clipped, near-collinear, clockwise, star-shaped and random polygons."""
    from services.perception.geometry import clip_convex, convex_hulls, regular_polygon

    rng = np.random.default_rng(seed)
    polys = []
    for _ in range(n_polys):
        kind = int(rng.integers(0, 7))
        c = rng.uniform(-150, 150, 2)
        if kind == 0:
            p = convex_hull(rng.normal(size=(int(rng.integers(3, 40)), 2)) * rng.uniform(0.01, 5, 2) + c)
        elif kind == 1:
            p = regular_polygon(c, float(rng.uniform(1e-4, 10)), int(rng.integers(3, 70)))
        elif kind == 2:
            p = clip_convex(convex_hull(rng.normal(size=(20, 2)) + c),
                            convex_hull(rng.normal(size=(20, 2)) + c + rng.normal(size=2)))
        elif kind == 3:
            p = regular_polygon(c, 3.0, 5)[[0, 2, 4, 1, 3]]  # a pentagram: left turns, twice around
        elif kind == 4:
            p = convex_hull(rng.normal(size=(15, 2)) + c)[::-1]  # clockwise
        elif kind == 5:
            p = convex_hull(rng.normal(size=(12, 2)) + c)
            if p.shape[0] >= 3:  # a vertex a hair off an edge
                p = np.vstack([p[:1], 0.5 * (p[0] + p[1]) + rng.normal(size=2) * 1e-13, p[1:]])
        else:
            p = rng.normal(size=(int(rng.integers(0, 8)), 2)) + c
        polys.append(p)
    for got, p in zip(convex_hulls(polys), polys):
        ref = convex_hull(p)
        assert got.shape == ref.shape and np.array_equal(got, ref)
