"""The unsafe region's batched primitives (services.fdii._region_fast, area_cells_many) give the
reference calls' results bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.fdii._region_fast import clip_many, hbar_rows, inside_any_blocks
from services.fdii.neighbour import area_bounds
from services.fdii.scan_match import inside_any
from services.fdii.unsafe_region import area_cells, area_cells_many
from services.perception.geometry import clip_by_halfplanes, convex_hull, halfplanes, hbar, regular_polygon
from services.perception.occupied_area import body_area

seeds = st.integers(0, 2**32 - 1)


def _area(rng: np.random.Generator, spread: float = 6.0):  # noqa: ANN202
    n = int(rng.integers(3, 30))
    pts = rng.normal(size=(n, 2)) * rng.uniform(0.2, 3.0, 2) + rng.uniform(-spread, spread, 2)
    return body_area(convex_hull(pts), "X", 0, float(rng.uniform(0.01, 0.5)))


@settings(max_examples=60, deadline=None)
@given(seeds)
def test_hbar_rows_is_hbar(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = _area(rng)
    for n in (1, 2, 3, int(rng.integers(4, 3000))):
        pts = rng.normal(size=(n, 2)) * 50
        assert np.array_equal(hbar_rows(pts, a.a_l, a.b_l), hbar(pts, a.a_l, a.b_l))


@settings(max_examples=60, deadline=None)
@given(seeds, st.booleans())
def test_inside_any_blocks_is_inside_any(seed: int, many: bool) -> None:
    """Both regimes (windows above 256 points, all points below), ties in y, empty blocks."""
    rng = np.random.default_rng(seed)
    areas = [_area(rng, 8.0) for _ in range(int(rng.integers(1, 8)))]
    blocks = []
    for _ in range(int(rng.integers(1, 6))):
        xy = rng.uniform(-10, 10, (int(rng.integers(0, 400 if many else 60)), 2))
        if rng.random() < 0.3:
            xy[:, 1] = np.round(xy[:, 1])
        blocks.append(xy[np.argsort(xy[:, 1], kind="stable")])
    xy = np.concatenate(blocks)
    ends = np.cumsum([b.shape[0] for b in blocks]).tolist()
    tol = rng.uniform(0.0, 0.4, xy.shape[0])
    bounds = area_bounds(areas)
    assert np.array_equal(inside_any_blocks(xy, ends, areas, tol, bounds), inside_any(xy, areas, tol, bounds))


@settings(max_examples=60, deadline=None)
@given(seeds)
def test_clip_many_is_clip_by_halfplanes(seed: int) -> None:
    """Overlapping, nested, disjoint and identical convex pairs, and 32-gon view polygons."""
    rng = np.random.default_rng(seed)
    jobs = []
    for _ in range(int(rng.integers(16, 60))):
        s = _area(rng).polygon_m
        kind = rng.integers(0, 4)
        if kind == 0:
            c = regular_polygon(rng.uniform(-6, 6, 2), float(rng.uniform(1, 8)), 32, outer=bool(rng.integers(0, 2)))
        elif kind == 1:
            c = s.copy()
        else:
            c = _area(rng).polygon_m
        a, b = halfplanes(c)
        h = s @ a.T + b[None, :] if rng.random() < 0.5 else None
        jobs.append((s, a, b, h))
    for got, job in zip(clip_many(jobs), jobs):
        ref = clip_by_halfplanes(*job)
        assert got.shape == ref.shape and np.array_equal(got, ref)


@settings(max_examples=40, deadline=None)
@given(seeds)
def test_area_cells_many_is_area_cells(seed: int) -> None:
    rng = np.random.default_rng(seed)
    areas = [_area(rng, 20.0) for _ in range(int(rng.integers(1, 8)))]
    spacing = float(rng.uniform(0.1, 0.5))
    for got, a in zip(area_cells_many(areas, spacing), areas):
        ref = area_cells(a, spacing)
        assert (got.nx, got.ny, got.step) == (ref.nx, ref.ny, ref.step)
        assert np.array_equal(got.flat, ref.flat) and np.array_equal(got.centres_m, ref.centres_m)
