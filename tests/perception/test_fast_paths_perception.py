"""The perception's fast paths give the reference (original, slow) results bit for bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimMap, Wall
from services.perception.bodies import KnownBody, body_point_mask
from services.perception.cluster import grid_components
from services.perception.geometry import oriented_rectangle, points_in_convex
from services.perception.observation import observe_above
from services.perception.prune import map_margin, map_mask, map_mask_bounded

seeds = st.integers(0, 2**31 - 1)


def _sensor(rng: np.random.Generator, columns: int = 256) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, 8)), -math.pi, 2 * math.pi / columns, columns, 50.0,
                       float(rng.choice([0.0, 0.06])), float(rng.choice([0.0, 0.05, 0.3])),
                       float(rng.choice([0.0, 0.0017, 0.01])))


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(0, 600), st.floats(0.0, 0.5), st.floats(0.5, 4.0))
def test_map_mask_bounded_is_map_mask_with_map_margin(seed: int, n: int, base: float, k: float) -> None:
    """map_mask_bounded == map_mask(., map_margin(.)): walls along the axes, meeting and diagonal;
    points on the wall faces, around their ends and tops, and anywhere."""
    rng = np.random.default_rng(seed)
    walls = [Wall((-30.0, 3.0), (30.0, 3.0), 3.0, 0.5), Wall((5.0, -8.0), (5.0, -2.0), 2.0, 0.3),
             Wall((0.0, -5.0), (0.0, 3.0), 3.0, 0.4)]  # (one meets the first: points on one near the other's end)
    x0, y0 = rng.uniform(-10, 10, 2)
    walls.append(Wall((float(x0), float(y0)), (float(x0 + rng.uniform(1, 8)), float(y0 + rng.uniform(-8, 8))), 2.5, 0.4))
    smap = SimMap(tuple(walls[: int(rng.integers(1, len(walls) + 1))]))
    w = smap.walls[int(rng.integers(0, len(smap.walls)))]
    t = rng.uniform(-0.2, 1.2, n)
    p0, p1 = np.array(w.start_m), np.array(w.end_m)
    d = p1 - p0
    nrm = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-12)
    off = rng.choice([-1.0, 1.0], n) * (0.5 * w.thickness_m + rng.normal(0, 0.3, n))
    xy = p0 + t[:, None] * d + off[:, None] * nrm
    anywhere = rng.random(n) < 0.2
    xy[anywhere] = rng.uniform(-30, 30, (int(anywhere.sum()), 2))
    z = rng.uniform(0.0, w.height_m + 1.0, n)
    pts = np.column_stack([xy, z]) if n else np.zeros((0, 3))
    s = _sensor(rng)
    sxyz = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), 1.7])
    ref = map_mask(pts, smap, map_margin(pts, sxyz, s, base, k))
    assert np.array_equal(map_mask_bounded(pts, smap, sxyz, s, base, k), ref)


def _ref_grid_components(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """The original grid_components (reference): (n, 2) cell indices and np.unique labels."""
    from services.perception.cluster import _OFFSETS

    n = xy.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0
    ij = np.floor(xy / cell_m).astype(np.int64)
    ij -= ij.min(axis=0) - 1
    width = int(ij[:, 1].max()) + 3
    keys = ij[:, 0] * width + ij[:, 1]
    cells, inv = np.unique(keys, return_inverse=True)
    m = cells.size
    rows, cols = [], []
    for di, dj in _OFFSETS:
        nk = cells + di * width + dj
        pos = np.minimum(np.searchsorted(cells, nk), m - 1)
        hit = cells[pos] == nk
        rows.append(np.nonzero(hit)[0])
        cols.append(pos[hit])
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    r, c = np.concatenate(rows), np.concatenate(cols)
    k, lab = connected_components(coo_matrix((np.ones(r.size, np.int8), (r, c)), shape=(m, m)), directed=False)
    return lab[inv], k


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(0, 500), st.sampled_from([0.2, 0.4, 1.0]))
def test_grid_components_match_reference(seed: int, n: int, cell: float) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.normal(size=(n, 2)) * rng.uniform(0.5, 10) + rng.uniform(-200, 200, 2)
    lab, k = grid_components(xy, cell)
    rlab, rk = _ref_grid_components(xy, cell)
    assert k == rk and np.array_equal(lab, rlab)


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(0, 400), st.floats(0.0, 0.6))
def test_body_point_mask_matches_reference(seed: int, n: int, tol: float) -> None:
    """body_point_mask with the body's cached footprint and half-planes == the original (fresh each call)."""
    rng = np.random.default_rng(seed)
    kb = KnownBody("B", Pose(float(rng.normal()), float(rng.normal()), 0.0, float(rng.uniform(-3, 3))),
                   BodySize(4.5, 1.8, 1.5))
    p = np.column_stack([rng.normal(size=(n, 2)) * 3, rng.uniform(0, 2.5, n)]) if n else np.zeros((0, 3))
    fp = oriented_rectangle(np.array([kb.pose.x_m, kb.pose.y_m]), 4.5, 1.8, kb.pose.yaw_rad)
    lo, hi = fp.min(axis=0) - tol - 1e-6, fp.max(axis=0) + tol + 1e-6
    ref = ((p[:, 2] <= 1.5 + tol) & (p[:, 0] >= lo[0]) & (p[:, 0] <= hi[0]) & (p[:, 1] >= lo[1])
           & (p[:, 1] <= hi[1]))
    idx = np.nonzero(ref)[0]
    if idx.size:
        ref[idx] = points_in_convex(p[idx, :2], fp, tol)
    for _ in range(2):  # the second call uses the cached footprint
        assert np.array_equal(body_point_mask(p, kb, tol), ref)
    assert np.array_equal(kb.footprint_m, fp) and not kb.footprint_m.flags.writeable


def _ref_observe_above(r: np.ndarray, sensor: SensorModel, pose: Pose, zeta: float, start: int,
                       mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The original grid part of observation._points (reference)."""
    valid = np.isfinite(r) & (r > 0) & (r <= sensor.max_range_m)
    if mask is not None:
        valid &= mask[None, :]
    el = sensor.elevation_rad
    r64 = r.astype(np.float64)
    zg = pose.z_m + r64 * np.sin(el)[:, None]
    valid &= zg > zeta
    flat = np.flatnonzero(valid)
    ch, col = np.divmod(flat, r.shape[1])
    rv = r64.ravel()[flat]
    az = sensor.azimuth_rad(start, r.shape[1]) + pose.yaw_rad
    ce = np.cos(el)[ch] * rv
    pts = np.column_stack([pose.x_m + ce * np.cos(az)[col], pose.y_m + ce * np.sin(az)[col], zg.ravel()[flat]])
    return pts, ch.astype(np.int32), ((start + col) % sensor.columns).astype(np.int32)


@settings(max_examples=80, deadline=None)
@given(seeds, st.sampled_from([1, 7, 64, 100, 256]), st.booleans())
def test_observe_above_matches_reference(seed: int, width: int, masked: bool) -> None:
    rng = np.random.default_rng(seed)
    s = _sensor(rng)
    r = rng.uniform(0.0, 60.0, (8, width)).astype(np.float32)
    r[rng.random(r.shape) < 0.2] = np.nan
    r[rng.random(r.shape) < 0.05] = 0.0
    r[rng.random(r.shape) < 0.05] = np.float32(s.max_range_m)
    start = int(rng.integers(0, s.columns))
    pose = Pose(float(rng.normal()), float(rng.normal()), 1.7, float(rng.uniform(-3, 3)))
    mask = rng.random(width) < 0.7 if masked else None
    o = observe_above(r, None, s, pose, 0.2, start, mask)
    pts, ch, col = _ref_observe_above(r, s, pose, 0.2, start, mask)
    assert np.array_equal(o.points_m, pts) and np.array_equal(o.channel, ch) and np.array_equal(o.column, col)


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(2, 600))
def test_cov_rows_is_np_cov(seed: int, n: int) -> None:
    """detector._cov_rows (fit_box's principal axis) == np.cov bit for bit."""
    from services.perception.detector import _cov_rows

    rng = np.random.default_rng(seed)
    xy = rng.normal(size=(n, 2)) * rng.uniform(0.01, 5, 2) + rng.uniform(-200, 200, 2)
    if rng.random() < 0.2:
        xy[:, 1] = xy[0, 1]  # degenerate (a line)
    m = (xy - xy.mean(axis=0)).T
    got, ref = _cov_rows(m), np.cov(m)
    assert got.shape == ref.shape and np.array_equal(got, ref)


def _ref_witness_returns(xy: np.ndarray, tol_m: float, nb, k_sigma: float, cell_m: float) -> int:  # noqa: ANN001
    """The original scan_match.witness_returns (reference): a box mask over all of j's returns."""
    from services.fdii.visibility import margin_for
    from services.perception.geometry import convex_hull

    q = nb.obstacle_xy
    if q.shape[0] == 0 or xy.shape[0] == 0:
        return 0
    d = float(np.hypot(*(xy.mean(axis=0) - nb.sensor_xyz[:2])))
    tol = float(tol_m) + float(margin_for(nb.sensor, np.array(d), k_sigma)) + cell_m
    lo, hi = xy.min(axis=0) - tol, xy.max(axis=0) + tol
    near = q[(q[:, 0] >= lo[0]) & (q[:, 0] <= hi[0]) & (q[:, 1] >= lo[1]) & (q[:, 1] <= hi[1])]
    if near.shape[0] == 0:
        return 0
    hull = convex_hull(xy)
    if hull.shape[0] < 3:
        d_min = np.min(np.hypot(near[:, None, 0] - xy[None, :, 0], near[:, None, 1] - xy[None, :, 1]), axis=1)
        return int((d_min <= tol).sum())
    return int(points_in_convex(near, hull, tol).sum())


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(0, 400), st.integers(1, 60))
def test_witness_returns_matches_reference(seed: int, n_obst: int, n_subj: int) -> None:
    """witness_returns (the hull of each subject remembered by its bytes) == the original."""
    from services.fdii.neighbour import NeighbourData
    from services.fdii.scan_match import witness_returns

    rng = np.random.default_rng(seed)
    s = _sensor(rng)
    q = np.round(rng.normal(size=(n_obst, 2)) * rng.uniform(0.5, 6), int(rng.choice([1, 3, 12])))  # ties in x
    nb = NeighbourData("J", s, np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), 1.7]), {}, [], [], None, 0,
                       np.ascontiguousarray(q + rng.uniform(-2, 2, 2)))
    for _ in range(3):
        xy = rng.normal(size=(n_subj, 2)) * rng.uniform(0.05, 3) + rng.uniform(-3, 3, 2)
        if rng.random() < 0.2:
            xy[:, 1] = xy[0, 1]  # a degenerate (flat) subject
        tol = float(rng.uniform(0.0, 0.3))
        for _ in range(2):  # the second time with the remembered hull
            assert witness_returns(xy, tol, nb, 3.0, 0.4) == _ref_witness_returns(xy, tol, nb, 3.0, 0.4)
