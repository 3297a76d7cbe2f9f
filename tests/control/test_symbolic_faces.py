"""The face choice and the applied-step check inside the built CasADi function (qp.select_sym,
qp.shortfall_sym) agree with the numpy reference implementations in faces.py on random
geometry, and the whole built function reproduces the numpy pipeline (warm start, faces,
QP, rollout, shortfall of eq. 5)."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from services.control import MpcConfig
from services.control import polygons as poly
from services.control.faces import FaceCache, select_faces, step_shortfall
from services.control.qp import build

MAX_FACES = 8


def _geometry(rng, P: int, radius: float):
    """P random convex polygons (3..MAX_FACES faces) near the origin, ego-inflated by
    ``radius`` and padded to MAX_FACES by FaceCache (as the controller sees them)."""
    polys = []
    for _ in range(P):
        c = rng.uniform(-3.0, 3.0, 2)
        pts = c + rng.uniform(0.2, 1.5) * rng.normal(size=(int(rng.integers(3, 12)), 2))
        hull = poly.convex_hull(pts)
        if len(hull) < 3:
            hull = poly.regular_polygon(c, 0.7, int(rng.integers(3, MAX_FACES + 1)))
        polys.append(hull)
    return FaceCache(P, MAX_FACES, radius)(polys, np.zeros(2))[:3]


def _cfg(T: int, gamma: float = 0.2) -> MpcConfig:
    return MpcConfig(horizon=T, gamma=gamma, max_faces=MAX_FACES, max_polygons=3, prebuild=False)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3), st.sampled_from([1, 3, 6]),
       st.floats(0.0, 1.0), st.floats(0.01, 2.0))
def test_symbolic_face_choice_matches_select_faces(seed, P, T, radius, spread):
    """Same face per polygon and step (a_sel, b_sel bitwise) and the same hbar(x[0]) (up to
    the rounding of a_l . s: numpy's matmul may fuse), for x[0] outside, inside the margin
    or deep inside a polygon."""
    rng = np.random.default_rng(seed)
    A, B, counts = _geometry(rng, P, radius)
    s_bar = rng.uniform(-4.0, 4.0, 2) + np.cumsum(rng.normal(scale=spread, size=(T + 1, 2)), axis=0)
    h0 = A @ s_bar[0] + B
    a_np, b_np = select_faces(A, B, h0, s_bar)
    qp = build(_cfg(T), P)
    a_ca, b_ca, hbar0 = (np.asarray(v).ravel() for v in
                         qp.select(s_bar.T, A.reshape(-1), B.reshape(-1)))
    np.testing.assert_array_equal(a_ca, a_np.reshape(-1))
    np.testing.assert_array_equal(b_ca, b_np.reshape(-1))
    np.testing.assert_allclose(hbar0, h0.max(axis=1), rtol=0, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3), st.floats(0.05, 1.0), st.floats(0.0, 1.0),
       st.floats(0.001, 1.0), st.booleans())
def test_symbolic_shortfall_matches_step_shortfall(seed, P, gamma, radius, step, moving):
    """Also with moving polygons (faces growing by g during the step)."""
    rng = np.random.default_rng(seed)
    A, B, _ = _geometry(rng, P, radius)
    s0 = rng.uniform(-4.0, 4.0, 2)
    s1 = s0 + rng.normal(scale=step, size=2)
    h0 = A @ s0 + B
    grow = rng.uniform(0.0, 0.1, P) if moving else np.zeros(P)
    ref = step_shortfall(A, B, h0, h0.max(axis=1), s1, 1.0 - gamma, grow)
    qp = build(_cfg(3, gamma), P)
    got = float(qp.shortfall(s0, s1, A.reshape(-1), B.reshape(-1), grow))
    assert abs(got - ref) <= 1e-12


def test_shortfall_sign_decides_the_dcbf():
    """A step along a face's normal: meets eq. 5 exactly up to the DCBF bound, misses beyond."""
    A, B, _, _ = FaceCache(1, MAX_FACES, 0.0)([poly.regular_polygon((0.0, 0.0), 1.0, 4, np.pi / 4)],
                                           np.zeros(2))
    gamma, s0 = 0.2, np.array([3.0, 0.0])               # hbar(s0) = 2, face x = 1
    qp = build(_cfg(3, gamma), 1)
    sf = lambda s1, g=0.0: float(qp.shortfall(s0, s1, A.reshape(-1), B.reshape(-1), [g]))  # noqa: E731
    assert sf(np.array([2.7, 0.0])) < 0.0 < sf(np.array([2.5, 0.0]))
    np.testing.assert_allclose(sf(np.array([2.6, 0.0])), 0.0, atol=1e-12)
    # a polygon growing by g = 0.1 during the step: the bound lies 0.1 m further out
    np.testing.assert_allclose(sf(np.array([2.7, 0.0]), 0.1), 0.0, atol=1e-12)
    assert sf(np.array([2.65, 0.0]), 0.1) > 0.0


def _numpy_pipeline(qp, cfg, x, xr, U_prev, X_prev, A, B, grow):
    """The previous Python path: shifted warm start, select_faces, the QP data function with
    the chosen faces, the conic, the rollout and step_shortfall (double integrator)."""
    from services.control.qp import model_of

    m, T = model_of(cfg), cfg.horizon
    U = np.concatenate([U_prev[2:], U_prev[-2:]])
    Xb = np.concatenate([X_prev[1:], X_prev[-1:]])
    Xb[0] = x
    h0 = A @ x[:2] + B
    hbar0 = h0.max(axis=1)
    a_sel, b_sel = select_faces(A, B, h0, Xb[:, :2])
    q, _, f = cfg.weights()
    w = _wsteps(cfg)
    p = np.concatenate([x, xr, q, f, U, a_sel.reshape(-1), b_sel.reshape(-1), hbar0, grow, w, [np.inf]])
    H, g, Ak, lba, uba = qp.data(p)
    lo, hi = (np.tile(v, T) for v in cfg.input_bounds)
    Z = np.asarray(qp.solver(h=H, g=g, a=Ak, lba=lba, uba=uba, lbx=np.r_[lo, 0.0],
                             ubx=np.r_[hi, np.inf], x0=np.r_[U, 0.0])["x"]).ravel()
    Us, sigma = Z[:-1], Z[-1]                 # the slack of the moving polygons' rows
    X = [x]
    for t in range(T):
        X.append(m.f(X[-1], Us[2 * t:2 * t + 2]))
    relaxed = grow * w[1] - sigma * (grow > 0.0)
    return Us, np.array(X), step_shortfall(A, B, h0, hbar0, X[1][:2], 1.0 - cfg.gamma, relaxed), sigma


def _wsteps(cfg):
    """Growth steps w_t = min(t, N) of the lookahead (what SafeController passes)."""
    return np.minimum(np.arange(cfg.horizon + 1), cfg.growth_steps).astype(float)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 2), st.booleans())
@example(12288, 2, False)           # |U| ~ 800: an absolute 1e-12 was below float rounding
def test_built_function_reproduces_the_numpy_pipeline(seed, P, moving):
    rng = np.random.default_rng(seed)
    cfg, T = _cfg(6), 6
    A, B, _ = _geometry(rng, P, 0.5)
    grow = rng.uniform(0.0, 0.06, P) if moving else np.zeros(P)
    qp = build(cfg, P)
    x = np.r_[rng.uniform(-6.0, 6.0, 2), rng.uniform(-1.0, 1.0, 2)]
    U_prev = rng.uniform(-0.3, 0.3, 2 * T)
    X_prev = x + np.cumsum(rng.normal(scale=0.05, size=(T + 1, 4)), axis=0)
    xr = np.r_[rng.uniform(-6.0, 6.0, 2), 0.0, 0.0]
    q, _, f = cfg.weights()
    lay = qp.offsets
    p = np.zeros(qp.n_param)
    p[lay["x0"]], p[lay["xr"]], p[lay["wq"]], p[lay["wf"]] = x, xr, q, f
    p[lay["uprev"]], p[lay["xprev"]], p[lay["warm"]] = U_prev, X_prev.reshape(-1), 1.0
    p[lay["A"]], p[lay["B"]], p[lay["grow"]] = A.reshape(-1), B.reshape(-1), grow
    p[lay["wsteps"]], p[lay["vcap"]] = _wsteps(cfg), np.inf
    U, X, check = (np.asarray(v).ravel() for v in qp.fn(p))
    U_ref, X_ref, short_ref, sigma_ref = _numpy_pipeline(qp, cfg, x, xr, U_prev, X_prev, A, B, grow)
    assert check[1] == U.size + X.size                              # all finite
    # the same QP solved on the same data up to float reassociation: relative 1e-10 (U
    # reaches hundreds when the input bounds of _cfg are loose)
    np.testing.assert_allclose(U, U_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(X.reshape(-1, 4), X_ref, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(check[2], short_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(check[3], sigma_ref, rtol=1e-9, atol=1e-9)
    assert moving or check[0] > 1e-6 or check[3] == 0.0   # static rows only: no slack (if solved)
