"""The speed3 fast paths (neighbours / scan-match stages) give the reference results bit for bit."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from proto.scan import BodySize, Pose
from services.fdii.visibility import (BEAM_WINDOW, _min_grid, _min_table, beams_pass, free_space, window_min,
                                     window_min_grid)
from services.perception.bodies import KnownBody, body_point_mask
from services.fdii.neighbour import _touching
from services.perception.geometry import halfplanes, hbar, oriented_rectangle

seeds = st.integers(0, 2**32 - 1)


def _sensor(rng: np.random.Generator) -> SensorModel:
    channels = int(rng.integers(2, 40))
    columns = int(rng.integers(16, 600))
    el = np.sort(rng.uniform(math.radians(-30), math.radians(15), channels))[::-1]
    return SensorModel(el, float(rng.uniform(-math.pi, math.pi)), 2 * math.pi / columns, columns, 80.0, 0.03)


def _ref_beams_pass(beam_range_m, sensor, sensor_xyz, yaw_rad, points_m, tol_m):  # noqa: ANN001
    """beams_pass before the single-beam pre-test: every beam of the window gathered (reference)."""
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    out = np.zeros(n, dtype=bool)
    if n == 0 or beam_range_m.size == 0:
        return out
    el = sensor.elevation_rad
    order = np.argsort(el)
    el_asc = el[order]
    n_ch, n_col = el.size, sensor.columns
    if n_ch < 2:
        return out
    d = p - np.asarray(sensor_xyz, dtype=np.float64)[None, :]
    dh = np.hypot(d[:, 0], d[:, 1])
    d3 = np.hypot(dh, d[:, 2])
    tol = np.broadcast_to(np.asarray(tol_m, dtype=np.float64), (n,))
    el_p = np.arctan2(d[:, 2], dh)
    inside_fov = (el_p >= el_asc[0]) & (el_p <= el_asc[-1]) & (d3 > 1e-6)
    ci = np.interp(el_p, el_asc, np.arange(n_ch, dtype=np.float64))
    el_gap = (el_asc[-1] - el_asc[0]) / (n_ch - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        w_el = np.where(d3 > 1e-6, tol / d3, np.inf) / el_gap
        w_az = np.where(dh > 1e-6, tol / dh, np.inf) / sensor.azimuth_step_rad
    ca = (np.arctan2(d[:, 1], d[:, 0]) - yaw_rad - sensor.azimuth_start_rad) / sensor.azimuth_step_rad
    ch_lo = np.floor(ci - w_el)
    ch_hi = np.ceil(ci + w_el)
    col_lo = np.floor(ca - w_az)
    col_hi = np.ceil(ca + w_az)
    ok = inside_fov & (ch_lo >= 0) & (ch_hi <= n_ch - 1) & (ch_hi - ch_lo < BEAM_WINDOW[0]) \
        & (col_hi - col_lo < BEAM_WINDOW[1]) & np.isfinite(col_lo)
    k = np.nonzero(ok)[0]
    if k.size == 0:
        return out
    cho = np.arange(int((ch_hi[k] - ch_lo[k]).max()) + 1)
    colo = np.arange(int((col_hi[k] - col_lo[k]).max()) + 1)
    ch = ch_lo[k, None].astype(np.int64) + cho[None, :]
    ch_ok = ch <= ch_hi[k, None]
    col = col_lo[k, None].astype(np.int64) + colo[None, :]
    col_ok = col <= col_hi[k, None]
    rows = order[np.clip(ch, 0, n_ch - 1)]
    r = beam_range_m[rows[:, :, None], (col % n_col)[:, None, :]]
    need = (d3[k] + tol[k])[:, None, None]
    valid = ch_ok[:, :, None] & col_ok[:, None, :]
    out[k] = np.where(valid, r > need, True).all(axis=(1, 2))
    return out


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(0, 300), st.sampled_from([0.0, 0.02, 0.3, 2.0]))
def test_beams_pass_matches_reference(seed: int, n: int, tol_scale: float) -> None:
    rng = np.random.default_rng(seed)
    s = _sensor(rng)
    base = rng.uniform(1.0, 60.0, (s.elevation_rad.size, s.columns)).astype(np.float32)
    drop = rng.random(base.shape) < rng.uniform(0, 0.4)
    base[drop] = -np.inf
    if rng.random() < 0.2:
        base[rng.random(base.shape) < 0.1] = np.nan
    xyz = np.array([*rng.uniform(-5, 5, 2), rng.uniform(0.5, 2.5)])
    yaw = float(rng.uniform(-math.pi, math.pi))
    pts = np.column_stack([rng.uniform(-40, 40, (n, 2)) + xyz[:2], rng.uniform(-1, 3, n)])
    if n and rng.random() < 0.3:
        pts[: n // 3] = xyz + rng.normal(size=(n // 3, 3)) * 1e-7   # at the sensor
    tol = tol_scale * rng.random(n) if rng.random() < 0.7 else tol_scale
    got = beams_pass(base, s, xyz, yaw, pts, tol)
    ref = _ref_beams_pass(base, s, xyz, yaw, pts, tol)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)


def _ref_body_point_mask(points_m, body, tol_m, among=None):  # noqa: ANN001
    """body_point_mask with the whole pre-test on every point (reference)."""
    if points_m.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    fp = body.footprint_m
    lo, hi = fp.min(axis=0) - tol_m - 1e-6, fp.max(axis=0) + tol_m + 1e-6
    m = ((points_m[:, 2] <= body.size.height_m + tol_m) & (points_m[:, 0] >= lo[0]) & (points_m[:, 0] <= hi[0])
         & (points_m[:, 1] >= lo[1]) & (points_m[:, 1] <= hi[1]))
    if among is not None:
        m &= among
    if m.any():
        idx = np.nonzero(m)[0]
        a, b = halfplanes(fp)
        m[idx] = hbar(points_m[idx, :2], a, b) <= tol_m
    return m


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(0, 400), st.booleans())
def test_body_point_mask_matches_reference(seed: int, n: int, with_among: bool) -> None:
    rng = np.random.default_rng(seed)
    kb = KnownBody("B", Pose(float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)), 0.0,
                             float(rng.uniform(-math.pi, math.pi))),
                   BodySize(float(rng.uniform(1, 6)), float(rng.uniform(1, 3)), float(rng.uniform(1, 3))))
    pts = np.column_stack([rng.uniform(-10, 10, (n, 2)), rng.uniform(-1, 4, n)])
    if n and rng.random() < 0.2:
        pts[rng.random(n) < 0.1] = np.nan
    among = rng.random(n) < 0.7 if with_among else None
    tol = float(rng.choice([0.0, 0.05, 0.5, 3.0]))
    got = body_point_mask(pts, kb, tol, among)
    ref = _ref_body_point_mask(pts, kb, tol, among)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(1, 12), st.sampled_from([0.0, 0.1, 0.5, 2.0]))
def test_touching_matches_per_cluster(seed: int, n_c: int, tol: float) -> None:
    """match_clusters' batched / sampled hbar test = the per-cluster test, cluster by cluster."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 300, n_c)
    sizes[rng.random(n_c) < 0.3] = rng.integers(33, 3000)
    xy = np.concatenate([rng.normal(size=(k, 2)) * rng.uniform(0.1, 3.0) + rng.uniform(-8, 8, 2) for k in sizes])
    xy += rng.uniform(-200, 200, 2)
    if rng.random() < 0.1:
        xy[rng.random(xy.shape[0]) < 0.05] = np.nan
    perm = rng.permutation(xy.shape[0])
    clusters = np.split(perm, np.cumsum(sizes)[:-1])
    box = oriented_rectangle(xy[clusters[0][0]] + rng.normal(size=2) * 3, float(rng.uniform(1, 6)),
                             float(rng.uniform(1, 3)), float(rng.uniform(-math.pi, math.pi)))
    a, b = halfplanes(box)
    near = np.sort(rng.choice(n_c, int(rng.integers(1, n_c + 1)), replace=False))
    ref = [int(ci) for ci in near.tolist() if (hbar(xy[clusters[ci]], a, b) <= tol).any()]
    assert _touching(xy, clusters, near, a, b, tol) == ref


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_free_space_first_return_matches_reference(seed: int) -> None:
    """free_space's in-place first-return pass = the where / min reference (with NaN and +-inf)."""
    rng = np.random.default_rng(seed)
    s = _sensor(rng)
    r = rng.uniform(0.5, 90.0, (s.elevation_rad.size, int(rng.integers(1, s.columns + 1)))).astype(np.float32)
    for v in (np.nan, np.inf, -np.inf):
        r[rng.random(r.shape) < 0.1] = v
    h, zeta = float(rng.uniform(0.5, 2.5)), float(rng.uniform(0.0, 0.5))
    start = int(rng.integers(0, s.columns))
    fs = free_space(r, s, np.array([0.0, 0.0, h]), 0.0, zeta, 0.3, start)
    el = s.elevation_rad[:, None]
    with np.errstate(invalid="ignore"):
        hd = r * np.cos(el).astype(np.float32)
        z = h + r * np.sin(el).astype(np.float32)
        obst = np.isfinite(r) & (z > zeta)
    ref = np.full(s.columns, np.inf)
    ref[(start + np.arange(r.shape[1])) % s.columns] = np.where(obst, hd, np.inf).min(axis=0)
    assert np.array_equal(fs.first_return_m, ref)


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(1, 300), st.integers(0, 500))
def test_window_min_grid_matches_window_min(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    v = rng.uniform(0, 50, n)
    v[rng.random(n) < 0.2] = 0.0
    table = _min_table(v)
    c_lo = rng.integers(-3 * n, 3 * n, m)
    c_hi = c_lo + rng.integers(0, 2 * n + 2, m)
    got = window_min_grid(_min_grid(table), n, c_lo, c_hi)
    ref = window_min(table, n, c_lo, c_hi)
    assert got.dtype == ref.dtype and np.array_equal(got, ref)
