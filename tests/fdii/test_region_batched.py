"""The frame-batched unsafe-region paths (Theorem 1) give the per-item reference results bit for bit."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.fdii.neighbour import area_bounds
from services.fdii.unsafe_region import (_unseen_pieces_many, _verified_pieces, area_cells, area_stack, clip_to_many,
                                        unseen_pieces_frame, verified_pieces_many)
from services.perception.geometry import clip_convex, convex_hull, halfplanes
from services.perception.occupied_area import Area, body_area

seeds = st.integers(0, 2**32 - 1)


def _area(rng: np.random.Generator, spread: float = 6.0) -> Area:
    if rng.uniform() < 0.05:  # a degenerate area: >= 3 vertices, no half-plane
        p = np.repeat(rng.uniform(-spread, spread, (1, 2)), 3, axis=0)
        return Area(p, np.zeros((0, 2)), np.zeros(0), "X", "body", 0, 0.0)
    n = int(rng.integers(3, 30))
    pts = rng.normal(size=(n, 2)) * rng.uniform(0.2, 3.0, 2) + rng.uniform(-spread, spread, 2)
    return body_area(convex_hull(pts), "X", 0, float(rng.uniform(0.01, 0.5)))


def _neighbour(rng: np.random.Generator) -> SimpleNamespace:
    areas = [u for u in (_area(rng) for _ in range(int(rng.integers(0, 8)))) if not u.empty]
    return SimpleNamespace(areas=areas, bounds=area_bounds(areas))


def _reference(a: Area, nb: SimpleNamespace) -> list[np.ndarray]:
    """pieces_for's verified part for one neighbour (the near U_jm by bounding box)."""
    p = a.polygon_m
    lo, hi = p.min(axis=0), p.max(axis=0)
    if not nb.areas:
        return []
    a_lo, a_hi = nb.bounds
    near = np.nonzero((a_lo[:, 0] <= hi[0]) & (lo[0] <= a_hi[:, 0]) & (a_lo[:, 1] <= hi[1])
                      & (lo[1] <= a_hi[:, 1]))[0]
    if not near.size:
        return []
    return [q.polygon_m for q in _verified_pieces(a, [nb.areas[i] for i in near.tolist()], hi - lo,
                                                  (a_hi - a_lo)[near])]


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(1, 6))
def test_verified_pieces_many_match_per_neighbour(seed: int, n_nb: int) -> None:
    rng = np.random.default_rng(seed)
    a = _area(rng, 2.0)
    nbs = [_neighbour(rng) for _ in range(n_nb)]
    which = sorted(rng.choice(n_nb, size=int(rng.integers(1, n_nb + 1)), replace=False).tolist())
    p = a.polygon_m
    got = verified_pieces_many(a, area_stack(nbs), which, (p.min(axis=0), p.max(axis=0)))
    assert len(got) == len(which)
    for k, pieces in zip(which, got):
        ref = _reference(a, nbs[k])
        assert len(pieces) == len(ref)
        assert all(q.source == "verified" and np.array_equal(q.polygon_m, r) for q, r in zip(pieces, ref))


def test_area_stack_is_cached_per_neighbour_list() -> None:
    rng = np.random.default_rng(1)
    nbs = [_neighbour(rng) for _ in range(3)]
    s = area_stack(nbs)
    assert area_stack(list(nbs)) is s
    lo, hi = zip(*(nb.bounds for nb in nbs))
    assert np.array_equal(s.lo, np.concatenate(lo)) and np.array_equal(s.hi, np.concatenate(hi))
    assert s.starts == [0, *np.cumsum([len(nb.areas) for nb in nbs]).tolist()]
    assert [u.a_l.shape[0] for u in s.areas] == s.n_plane
    assert all(np.array_equal(halfplanes(u.polygon_m)[0], u.a_l) for u in s.areas if u.a_l.shape[0])


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 5), st.integers(1, 4))
def test_unseen_pieces_frame_matches_per_area(seed: int, n_areas: int, n_nb: int) -> None:
    rng = np.random.default_rng(seed)
    items = []
    for _ in range(n_areas):
        a = _area(rng, 4.0)
        if a.a_l.shape[0] == 0:
            continue
        cl = area_cells(a, float(rng.uniform(0.1, 0.5)), int(rng.integers(30, 400)))
        n = cl.centres_m.shape[0]
        dens = rng.uniform(0.0, 1.0, 2)
        ev = [(rng.uniform(size=n) < dens[0], rng.uniform(size=n) < dens[1]) for _ in range(n_nb)]
        items.append((a, cl, ev))
    got = unseen_pieces_frame(items)
    ref = [_unseen_pieces_many(a, cl, ev) for a, cl, ev in items]
    assert len(got) == len(ref)
    for g, r in zip(got, ref):
        assert [x[1] for x in g] == [x[1] for x in r]
        for (gp, _), (rp, _) in zip(g, r):
            assert len(gp) == len(rp) and all(np.array_equal(x, y) for x, y in zip(gp, rp))


@settings(max_examples=100, deadline=None)
@given(seeds, st.integers(1, 5))
def test_clip_to_many_matches_per_area(seed: int, n_areas: int) -> None:
    rng = np.random.default_rng(seed)
    areas = [_area(rng) for _ in range(n_areas)]
    hulls = [[convex_hull(rng.normal(size=(int(rng.integers(1, 40)), 2)) * 2 + rng.uniform(-6, 6, 2))
              for _ in range(int(rng.integers(0, 6)))] for _ in areas]
    got = clip_to_many(areas, hulls)
    for a, hs, g in zip(areas, hulls, got):
        assert len(g) == len(hs)
        for q, h in zip(g, hs):
            ref = clip_convex(a.polygon_m, h)
            assert q.shape == ref.shape and np.array_equal(q, ref)
