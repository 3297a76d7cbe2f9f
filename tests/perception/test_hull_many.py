"""convex_hull_many (batched Akl-Toussaint filter) against convex_hull, bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.perception.geometry import _hull_candidates, _hull_candidates_segments, convex_hull, convex_hull_many


def _sets(seed: int, n_sets: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_sets):
        kind = rng.integers(0, 5)
        n = int(rng.choice([0, 1, 2, 3, 10, 64, 65, 80, 200, 700]))
        if kind == 0:  # uniform
            p = rng.uniform(-50, 50, (n, 2))
        elif kind == 1:  # grid corners (unseen cells): many ties and collinear points
            c = rng.integers(-20, 20, (n, 2)) * 0.25 + 3.1
            p = c + rng.choice([-0.125, 0.125], (n, 2))
        elif kind == 2:  # collinear
            t = rng.uniform(0, 1, n)
            p = np.stack([1.0 + 3 * t, -2.0 + 5 * t], axis=1)
        elif kind == 3:  # coincident
            p = np.tile(rng.uniform(-5, 5, (1, 2)), (n, 1))
        else:  # a disc with duplicates
            a = rng.uniform(0, 2 * np.pi, n)
            p = np.stack([np.cos(a), np.sin(a)], axis=1) * 7 + 100.0
            if n:
                p[rng.integers(0, n, n // 3)] = p[0]
        out.append(p)
    return out


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 12))
def test_convex_hull_many_matches_convex_hull(seed: int, n_sets: int) -> None:
    sets = _sets(seed, n_sets)
    got = convex_hull_many(sets)
    for p, h in zip(sets, got):
        ref = convex_hull(p)
        assert h.shape == ref.shape and h.tobytes() == ref.tobytes()


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 12))
def test_hull_candidates_segments_match(seed: int, n_sets: int) -> None:
    sets = [p for p in _sets(seed, n_sets) if p.shape[0] >= 1]
    if not sets:
        return
    counts = np.array([p.shape[0] for p in sets], dtype=np.int64)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    got = _hull_candidates_segments(np.concatenate(sets), starts, counts)
    for p, c in zip(sets, got):
        ref = _hull_candidates(p)
        assert c.shape == ref.shape and c.tobytes() == ref.tobytes()
