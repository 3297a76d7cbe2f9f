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
