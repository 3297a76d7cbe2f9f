"""The bicycle (eq. 3) five-polygon scene reaches the goal with the exact applied-step DCBF
of eq. 5 (shortened first speed instead of braking), and the per-frame caches."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.bench.mpc import GOAL, GOAL_TOL_M, START, bicycle_polygons
from services.control import MpcConfig, SafeController, bicycle
from services.control import polygons as poly
from services.control.faces import FaceCache, largest_safe_scale, step_shortfall


def test_bicycle_five_polygons_reaches_goal_safely():
    """Bench scene: T = 20, five polygons. Previously the SQP's linearisation error missed the
    exact DCBF by ~8.5e-4 m, the car braked, and it stopped 5.35 m short for ever."""
    ctrl = SafeController(MpcConfig(model="bicycle", horizon=20, max_polygons=5, prebuild=False))
    model, polys = bicycle(), bicycle_polygons()
    d = GOAL - START
    x, clear, degraded = np.r_[np.arctan2(d[1], d[0]), START], np.inf, 0
    for _ in range(1500):
        res = ctrl.step(x, polys, GOAL)
        degraded += res.degraded
        xn = model.f(x, res.u)
        clear = min(clear, min(poly.segment_distance(x[1:], xn[1:], v) for v in polys) - 1.0)
        x = xn
        if np.linalg.norm(x[1:] - GOAL) < GOAL_TOL_M["bicycle"]:
            break
    assert np.linalg.norm(x[1:] - GOAL) < GOAL_TOL_M["bicycle"]
    assert degraded == 0 and clear >= -1e-9


@settings(max_examples=200, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5),
       st.floats(0.05, 1.0))
def test_largest_safe_scale_is_exact(px, py, dx, dy, gamma):
    """The scale returned meets the exact step check; a slightly longer step does not
    (unless the whole step is admissible); from outside s = 0 always qualifies."""
    a, b = poly.half_planes(poly.regular_polygon((0.0, 0.0), 0.8, 7))
    A, B, s0, ds = a[None], b[None], np.array([px, py]), np.array([dx, dy])
    h0 = A @ s0 + B
    hbar0, g1 = h0.max(axis=1), 1.0 - gamma
    s = largest_safe_scale(A, B, h0, hbar0, ds, g1)
    if hbar0[0] >= 0:
        assert s >= 0.0
    if s >= 0.0:
        assert step_shortfall(A, B, h0, hbar0, s0 + s * ds, g1) <= 1e-9
        if s < 1.0 - 1e-6:
            assert step_shortfall(A, B, h0, hbar0, s0 + min(1.0, s + 1e-3) * ds, g1) > 0


def test_face_cache_compares_contents():
    cache = FaceCache(max_polygons=3, max_faces=16, ego_radius_m=1.0)
    p = poly.regular_polygon((0.0, 0.0), 1.0, 6)
    s0 = np.array([5.0, 0.0])
    A1, B1, _, _ = cache([p], s0)
    v = cache.version
    A2, B2, _, _ = cache([p.copy()], s0)                    # a new array, same contents (FDII)
    assert cache.version == v and A2 is A1 and B2 is B1
    _, B3, _, _ = cache([p + 0.01], s0)                     # moved: rebuilt
    assert cache.version == v + 1 and not np.array_equal(B3, B1)
    many = [poly.regular_polygon((3.0 * k, 0.0), 0.5, 5) for k in range(5)]
    A4, B4, counts, _ = cache(many, s0)                     # > max_polygons: merged superset
    assert len(B4) == 3 and len(counts) == 3
