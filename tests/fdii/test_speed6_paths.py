"""speed6's fast paths give the plain computations' results bit for bit (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

from services.fdii.registration import _landscape
from services.fdii.neighbour import area_bounds
from services.fdii.unsafe_region import _sorted_by_x, in_victims_view
from services.perception.geometry import convex_hull
from services.perception.occupied_area import body_area

seeds = st.integers(0, 2**32 - 1)


def _ref_landscape(near: np.ndarray, si: np.ndarray, offs: np.ndarray, g: float) -> np.ndarray:
    """The direct formula per offset (the code before the table of terms)."""
    m, shape = offs.size, near.shape[1:]
    score = np.empty((m, m))
    near_x, near_y = near[0].ravel(), near[1].ravel()
    cy = si[:, 1:2] + offs[None, :]
    flat_y = si[:, 0:1] * shape[1] + cy
    for a, ox in enumerate(offs):
        cx, at = si[:, 0:1] + ox, flat_y + ox * shape[1]
        dx, dy = near_x.take(at) - cx, near_y.take(at) - cy
        d = np.sqrt((dx * dx + dy * dy).astype(np.float64)) * g
        score[a] = np.exp(-0.5 * (d / g) ** 2).sum(axis=0)
    return score


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_landscape_matches_the_direct_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 8))
    shape = (int(rng.integers(2 * k + 3, 120)), int(rng.integers(2 * k + 3, 120)))
    occ = np.ones(shape, dtype=bool)
    nf = int(rng.integers(1, 40))
    occ[rng.integers(0, shape[0], nf), rng.integers(0, shape[1], nf)] = False
    near = distance_transform_edt(occ, return_distances=False, return_indices=True)
    n = int(rng.integers(1, 4 * shape[0] * shape[1] // (2 * k + 1) ** 2 + 2))  # both of _landscape's paths
    si = np.stack([rng.integers(k, shape[0] - k, n), rng.integers(k, shape[1] - k, n)], axis=1)
    offs = np.arange(-k, k + 1)
    g = float(rng.choice([0.1, 0.05, rng.uniform(0.01, 1.0)]))
    assert _landscape(near, si, offs, g).tobytes() == _ref_landscape(near, si, offs, g).tobytes()


def _area(rng: np.random.Generator):
    pts = rng.normal(size=(int(rng.integers(3, 20)), 2)) * rng.uniform(0.3, 3.0, 2) + rng.uniform(-8, 8, 2)
    return body_area(convex_hull(pts), "X", 0, float(rng.uniform(0.0, 0.4)))


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_in_victims_view_by_x_matches_the_box_test(seed: int) -> None:
    rng = np.random.default_rng(seed)
    holders = [a for a in (_area(rng) for _ in range(int(rng.integers(1, 8)))) if not a.empty]
    h_lo, h_hi = area_bounds(holders)
    xy = rng.uniform(-10, 10, (int(rng.integers(1, 400)), 2))
    if rng.random() < 0.5:  # returns inside the holders and repeated x
        xy = np.concatenate([xy, *(h.polygon_m.mean(axis=0) + rng.normal(size=(20, 2)) * 0.3 for h in holders)])
        xy[::7, 0] = xy[0, 0]
    by_x = _sorted_by_x(xy)
    for _ in range(6):
        u = _area(rng)
        if not u.empty:
            assert in_victims_view(u, xy, holders, h_lo, h_hi, by_x) == in_victims_view(u, xy, holders, h_lo, h_hi)
