"""The batched FDII fast paths give the pairwise / loop reference results bit for bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii.unsafe_region import _clip_to, _intersect_overlapping, _verified_pieces
from services.fdii.visibility import _contains, angular_columns, dense_ground_reach
from services.perception.geometry import clip_convex, convex_hull
from services.perception.occupied_area import body_area

seeds = st.integers(0, 2**32 - 1)


def _area(rng: np.random.Generator, spread: float = 6.0):
    n = int(rng.integers(3, 30))
    pts = rng.normal(size=(n, 2)) * rng.uniform(0.2, 3.0, 2) + rng.uniform(-spread, spread, 2)
    return body_area(convex_hull(pts), "X", 0, float(rng.uniform(0.01, 0.5)))


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(1, 8))
def test_verified_pieces_match_pairwise(seed: int, n_u: int) -> None:
    rng = np.random.default_rng(seed)
    a = _area(rng)
    us = [_area(rng) for _ in range(n_u)]
    ea = np.ptp(a.polygon_m, axis=0)
    eus = np.array([np.ptp(u.polygon_m, axis=0) for u in us])
    got = [p.polygon_m for p in _verified_pieces(a, us, ea, eus)]
    ref = [q for q in (_intersect_overlapping(a, u, ea, eu) for u, eu in zip(us, eus)) if q.shape[0] >= 3]
    assert len(got) == len(ref) and all(np.array_equal(g, r) for g, r in zip(got, ref))


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(1, 8))
def test_clip_to_matches_clip_convex(seed: int, n_h: int) -> None:
    rng = np.random.default_rng(seed)
    a = _area(rng)
    hulls = [convex_hull(rng.normal(size=(int(rng.integers(1, 40)), 2)) * 2 + rng.uniform(-6, 6, 2))
             for _ in range(n_h)]
    for got, h in zip(_clip_to(a, hulls), hulls):
        ref = clip_convex(a.polygon_m, h)
        assert got.shape == ref.shape and np.array_equal(got, ref)


def _sensor(channels: int = 32, columns: int = 512) -> SensorModel:
    el = np.linspace(math.radians(-25), math.radians(15), channels)
    return SensorModel(el, -math.pi, 2 * math.pi / columns, columns, 80.0, 0.03)


def _ref_dense_ground_reach(r, sensor, height_m, min_obstacle_height_m, view_m):  # noqa: ANN001
    """The original channel loop (reference)."""
    down = np.nonzero(sensor.elevation_rad < -1e-6)[0]
    if down.size == 0:
        return np.zeros(r.shape[1])
    g = height_m / np.tan(-sensor.elevation_rad[down])
    order = np.argsort(g)
    down, g = down[order], g[order]
    ratio_ok = 1.0 - min(min_obstacle_height_m, height_m) / height_m
    valid = np.isfinite(r[down])
    reach = np.zeros(r.shape[1])
    alive = np.ones(r.shape[1], dtype=bool)
    prev = np.zeros(r.shape[1])
    for i in range(g.size):
        if g[i] > view_m:
            break
        v = valid[i] & alive
        ok = (prev >= ratio_ok * g[i]) | (i == 0)
        alive &= ~(valid[i] & ~ok)
        v &= ok
        prev = np.where(v, g[i], prev)
        reach = np.where(v, g[i], reach)
    return reach


@settings(max_examples=60, deadline=None)
@given(seeds, st.floats(0.0, 0.6), st.floats(0.05, 1.0), st.floats(5.0, 90.0))
def test_dense_ground_reach_matches_loop(seed: int, drop: float, h_min: float, view: float) -> None:
    rng = np.random.default_rng(seed)
    s = _sensor()
    r = rng.uniform(1, 60, size=(s.channels, 64)).astype(np.float32)
    r[rng.random(r.shape) < drop] = np.nan
    got = dense_ground_reach(r, s, 1.8, h_min, view)
    assert np.array_equal(got, _ref_dense_ground_reach(r, s, 1.8, h_min, view))


def _ref_angular_columns(sensor, sensor_xyz, yaw_rad, polygons, pad_columns=2):  # noqa: ANN001
    """The original polygon-by-polygon loop (reference)."""
    mask = np.zeros(sensor.columns, dtype=bool)
    step = sensor.azimuth_step_rad
    for poly in polygons:
        if poly.shape[0] == 0:
            continue
        rel = poly - sensor_xyz[None, :2]
        if np.hypot(rel[:, 0], rel[:, 1]).min() < 1e-6 or _contains(poly, sensor_xyz[:2]):
            mask[:] = True
            return mask
        ang = np.arctan2(rel[:, 1], rel[:, 0])
        ref = ang[0]
        off = (ang - ref + math.pi) % (2 * math.pi) - math.pi
        lo, hi = ref + off.min(), ref + off.max()
        c_lo = int(math.floor((lo - yaw_rad - sensor.azimuth_start_rad) / step)) - pad_columns
        c_hi = int(math.ceil((hi - yaw_rad - sensor.azimuth_start_rad) / step)) + pad_columns
        mask[np.arange(c_lo, c_hi + 1) % sensor.columns] = True
    return mask


@settings(max_examples=150, deadline=None)
@given(seeds, st.integers(0, 12))
def test_angular_columns_matches_loop(seed: int, n_poly: int) -> None:
    rng = np.random.default_rng(seed)
    s = _sensor()
    polys = []
    for _ in range(n_poly):
        n = int(rng.integers(0, 10))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        polys.append(np.stack([np.cos(ang), np.sin(ang)], axis=1) * rng.uniform(0.1, 6) + rng.uniform(-25, 25, 2))
    xyz = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 1.8])
    yaw = float(rng.uniform(-4, 4))
    assert np.array_equal(angular_columns(s, xyz, yaw, polys), _ref_angular_columns(s, xyz, yaw, polys))


def _bench_frame(seed: int, n_nb: int):  # noqa: ANN202
    """One 16x512 bench street frame: (the victim's NeighbourView, a function that runs
    run_fdii on it with the neighbours' decoded replies)."""
    from services.bench.fdii import frames
    from services.fdii import FdiiConfig, NeighbourView, run_fdii
    from services.node.fdii_adapter import neighbour_view

    (me, replies), = frames(16, 512, n_nb, n_scans=1, seed=seed)[0]
    victim = NeighbourView(me.vehicle_id, me.ranges_m, me.sensor, me.pose, me.body_pose, me.body, me.extra_points_m)
    return lambda: run_fdii(victim, [neighbour_view(sf) for sf in replies], FdiiConfig(), None, 0, 0)


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 1000), st.integers(1, 3))
def test_regions_for_areas_is_region_for_area(seed: int, n_nb: int) -> None:
    """The frame's unsafe region with all exact clips in one batch == area by area (clip by clip)."""
    import services.fdii.pipeline as pipeline
    import services.perception.geometry as geo
    from services.fdii.unsafe_region import region_for_area

    fdii = _bench_frame(seed, n_nb)

    def unsafe():  # noqa: ANN202
        return fdii().unsafe_region

    saved = geo._MANY_MIN
    try:
        geo._MANY_MIN = 0  # the lockstep clips even for a small frame
        got = unsafe()
    finally:
        geo._MANY_MIN = saved
    batched = pipeline.regions_for_areas
    try:
        pipeline.regions_for_areas = lambda subjects, nbs, views, sp, ks: [
            region_for_area(a, v, nbs, views, sp, ks, c, e) for a, v, c, e in subjects]
        ref = unsafe()
    finally:
        pipeline.regions_for_areas = batched
    assert ref and len(got) == len(ref)
    for g, r in zip(got, ref):
        assert g.source == r.source and np.array_equal(g.vertices_m, r.vertices_m)


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 1000), st.integers(1, 3))
def test_scan_match_many_is_scan_match(seed: int, n_nb: int) -> None:
    """Lemma 2 for all subjects per neighbour in one pass == scan_match subject by subject."""
    import services.fdii.pipeline as pipeline
    from services.fdii.scan_match import scan_match

    fdii = _bench_frame(seed, n_nb)

    def verdicts():  # noqa: ANN202
        rep = fdii()
        return [(v.subject, v.index, v.verdict, v.attack_class, v.evidence) for v in rep.verdicts]

    got = verdicts()
    batched = pipeline.scan_match_many
    try:
        pipeline.scan_match_many = lambda subjects, nb, xyz, sensor, k: [
            scan_match(s.points_m, nb, s.areas, xyz, sensor, k, s.surface_depth_m, s.surface_confirms,
                       s.witness_cell_m, s.passed) for s in subjects]
        ref = verdicts()
    finally:
        pipeline.scan_match_many = batched
    assert got == ref
