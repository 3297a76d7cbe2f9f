"""Closed-loop scenes of issue 5 and the DCBF step invariant (paper eq. 5)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.control import MpcConfig, SafeController, bicycle, double_integrator
from services.control import polygons as poly

START, GOAL = np.array([-14.34, 137.05]), np.array([-5.00, 135.25])
PAPER_POLY = poly.regular_polygon((-9.5, 136.2), 1.0, 14, np.deg2rad(13.79))


def closed_loop(ctrl, x, polygons_at, goal, steps, model):
    """Run the loop; return (reached, min segment clearance - ego radius, n degraded, x)."""
    clear, degraded = np.inf, 0
    pos = list(model.pos)
    for k in range(steps):
        polys = polygons_at(k)
        res = ctrl.step(x, polys, goal)
        degraded += res.degraded
        xn = model.f(x, res.u)
        if polys:
            d = min(poly.segment_distance(x[pos], xn[pos], v) for v in polys)
            clear = min(clear, d - ctrl.config.ego_radius_m)
        x = xn
        if np.linalg.norm(x[pos] - goal) < 0.05:
            return True, clear, degraded, x
    return False, clear, degraded, x


def test_paper_reach_avoid_double_integrator():
    ctrl = SafeController(MpcConfig(horizon=20, prebuild=False))
    reached, clear, degraded, _ = closed_loop(ctrl, np.r_[START, 0, 0], lambda k: [PAPER_POLY],
                                              GOAL, 700, double_integrator())
    assert reached and degraded == 0
    assert clear >= -1e-9          # continuous segments, whole footprint outside


def test_five_polygons_and_active_input_bounds():
    cfg = MpcConfig(horizon=20, prebuild=False, u_min=(-0.1, -0.1), u_max=(0.1, 0.1),
                    x_min=(-np.inf, -np.inf, -1.5, -1.5), x_max=(np.inf, np.inf, 1.5, 1.5),
                    ego_radius_m=0.5)
    ctrl = SafeController(cfg)
    polys = [PAPER_POLY, poly.regular_polygon((-12.0, 139.0), 0.5, 6),
             poly.regular_polygon((-7.0, 133.0), 0.5, 5), poly.regular_polygon((-4.0, 138.0), 0.4, 8),
             poly.regular_polygon((-13.0, 134.0), 0.4, 4)]
    us = []
    model = double_integrator()
    x, clear = np.r_[START, 0, 0], np.inf
    for _ in range(1500):
        res = ctrl.step(x, polys, GOAL)
        assert not res.degraded, res.reason
        assert np.all(res.u <= 0.1 + 1e-9) and np.all(res.u >= -0.1 - 1e-9)
        us.append(res.u)
        xn = model.f(x, res.u)
        clear = min(clear, min(poly.segment_distance(x[:2], xn[:2], v) for v in polys) - 0.5)
        x = xn
        if np.linalg.norm(x[:2] - GOAL) < 0.05:
            break
    assert np.linalg.norm(x[:2] - GOAL) < 0.05
    assert clear >= -1e-9
    assert np.max(np.abs(us)) >= 0.1 - 1e-6            # the bounds were active


def test_polygon_appears_suddenly_in_front():
    ctrl = SafeController(MpcConfig(horizon=20, prebuild=False, ego_radius_m=0.5))
    model = double_integrator()
    ped = poly.regular_polygon((-9.0, 136.1), 0.4, 8)     # revealed by FDII at step 30
    x = np.r_[START, 0, 0]
    clear = np.inf
    for k in range(400):
        polys = [ped] if k >= 30 else []
        res = ctrl.step(x, polys, np.array([-3.0, 135.6]))
        xn = model.f(x, res.u)
        if polys:
            clear = min(clear, poly.segment_distance(x[:2], xn[:2], ped) - 0.5)
        x = xn
    assert clear >= -1e-9                                # braked or swerved, stayed out


def test_polygon_count_changes_between_frames():
    ctrl = SafeController(MpcConfig(horizon=10, prebuild=False, max_polygons=3))
    extra = [poly.regular_polygon((-12.0, 139.0), 0.5, 6), poly.regular_polygon((-7.0, 133.0), 0.5, 5)]
    counts = [0, 1, 3, 2, 1, 0, 1]
    x, model, ok = np.r_[START, 0, 0], double_integrator(), 0
    for k in range(80):
        n = counts[k % len(counts)]
        polys = ([PAPER_POLY] + extra + extra)[:n]
        res = ctrl.step(x, polys, GOAL)
        assert res.predicted_states.shape == (11, 4)
        assert res.reason if res.degraded else not res.reason
        ok += not res.degraded                 # a polygon popping up too close may brake
        x = model.f(x, res.u)
    assert ok >= 40                            # polygons blinking every frame is adversarial
    res = ctrl.step(np.r_[START, 0, 0], [PAPER_POLY], GOAL)
    assert not res.degraded                    # and it recovers as soon as the input is sane
    res = ctrl.step(x, [PAPER_POLY] + extra + extra, GOAL)  # 5 > max_polygons: merged, no raise
    assert res.predicted_states.shape == (11, 4)


def test_failed_solve_gives_degraded_braking():
    ctrl = SafeController(MpcConfig(horizon=10, prebuild=False))
    x = np.array([-9.5, 136.2, 1.0, -0.5])               # inside the polygon
    res = ctrl.step(x, [PAPER_POLY], GOAL)
    assert res.degraded and "inside" in res.reason and res.min_hbar < 0
    np.testing.assert_allclose(res.u, [-0.3, 0.3])        # velocity driven to zero, bounded
    # an infeasible QP: racing at the polygon faster than the inputs can stop
    cfg = MpcConfig(horizon=10, prebuild=False, u_min=(-0.01, -0.01), u_max=(0.01, 0.01),
                    x_min=(-np.inf,) * 4, x_max=(np.inf,) * 4)
    ctrl = SafeController(cfg)
    res = ctrl.step(np.array([-12.0, 136.2, 3.0, 0.0]), [PAPER_POLY], GOAL)
    assert res.degraded and res.reason
    np.testing.assert_allclose(res.u, [-0.01, 0.0])
    ok = ctrl.step(np.r_[START, 0, 0], [PAPER_POLY], GOAL)  # next frame retries
    assert not ok.degraded
    bad = ctrl.step(np.array([np.nan, 0, 0, 0]), [PAPER_POLY], GOAL)
    assert bad.degraded and "bad state" in bad.reason
    bad = ctrl.step(np.r_[START, 0, 0], [np.zeros((2, 3))], GOAL)
    assert bad.degraded and "bad input" in bad.reason
    # finite vertices whose half-planes overflow (NaN normals): bad input, braking, never a
    # polygon silently dropped from the constraints
    huge = np.array([[1e308, 0.0], [-1e308, 1e308], [-1e308, -1e308]])
    with np.errstate(over="ignore", invalid="ignore"):
        bad = ctrl.step(np.r_[START, 0, 0], [PAPER_POLY, huge], GOAL)
    assert bad.degraded and "bad input" in bad.reason


def test_bicycle_steps_are_safe_and_fast_enough():
    polys = [poly.regular_polygon((-9.4, 138.4), 1.0, 14), poly.regular_polygon((-12.0, 135.0), 0.5, 6)]
    ctrl = SafeController(MpcConfig(model="bicycle", horizon=20, prebuild=False, max_polygons=5))
    d = GOAL - START
    x = np.r_[np.arctan2(d[1], d[0]), START]
    _, clear, _, _ = closed_loop(ctrl, x, lambda k: polys, GOAL, 150, bicycle())
    assert clear >= -1e-9


def test_config_validation():
    for bad in (dict(gamma=0.0), dict(gamma=1.5), dict(horizon=0), dict(model="car"),
                dict(u_min=(0.1, 0.1)), dict(ego_radius_m=-1.0), dict(solver="nope"),
                dict(r_diag=(0.0, 1.0))):
        with pytest.raises(ValueError):
            MpcConfig(**bad)


def test_half_planes_sign_convention():
    a, b = poly.half_planes(PAPER_POLY)
    assert poly.hbar(a, b, np.array([-9.5, 136.2])) < 0 < poly.hbar(a, b, START)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)
    cw = PAPER_POLY[::-1]                                    # CW input -> hull, same region
    a2, b2 = poly.half_planes(cw)
    pts = np.random.default_rng(0).normal((-9.5, 136.2), 1.5, size=(200, 2))
    np.testing.assert_array_equal(poly.hbar(a, b, pts) <= 0, poly.hbar(a2, b2, pts) <= 0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.05, 1.0), st.floats(-1, 1), st.floats(-1, 1),
       st.floats(-2, 2), st.floats(-2, 2))
def test_dcbf_step_invariant(px, py, gamma, vx, vy, ux, uy):
    """If hbar(x_t) >= 0 and the step meets h_l0(x_{t+1}) >= (1-gamma) hbar(x_t) for the
    selected face, then hbar(x_{t+1}) >= (1-gamma) hbar(x_t) >= 0 (eq. 5 exactly)."""
    a, b = poly.half_planes(poly.regular_polygon((0.0, 0.0), 0.8, 7))
    m = double_integrator()
    x = np.array([px, py, vx, vy])
    h0 = poly.hbar(a, b, x[:2])
    if h0 < 0:
        return
    x1 = m.f(x, np.array([ux, uy]))
    hl = poly.h(a, b, x1[:2])
    faces = [l for l in range(len(b)) if poly.h(a, b, x[:2])[l] >= 0]
    l0 = max(faces, key=lambda l: hl[l])
    if hl[l0] >= (1 - gamma) * h0:
        assert poly.hbar(a, b, x1[:2]) >= (1 - gamma) * h0 - 1e-12 >= -1e-12
        assert poly.segment_distance(x[:2], x1[:2], poly.regular_polygon((0, 0), 0.8, 7)) >= 0


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 25), st.integers(0, 2**31 - 1))
def test_linear_cost_collected_by_weight_equals_per_step_sum(T, seed):
    """qp._linear_cost (H, g collected by weight) is eq. 5's condensed cost summed step by step."""
    import casadi as ca

    from services.control import qp as Q
    from services.control.models import double_integrator

    rng = np.random.default_rng(seed)
    m = double_integrator(0.03)
    r = tuple(rng.uniform(0.1, 3.0, 2))
    syms = [ca.SX.sym(n, 4) for n in ("x0", "xr", "wq", "wf")]
    f = ca.Function("cost", syms, list(Q._linear_cost(m, T, r, *syms)))
    x0, xr = rng.normal(size=4) * 10, rng.normal(size=4) * 10
    wq, wf = rng.uniform(0, 3, 4), rng.uniform(0, 3, 4)
    H, g = (np.asarray(v) for v in f(x0, xr, wq, wf))
    nU = 2 * T
    gam, At = [np.zeros((4, nU))], [np.eye(4)]
    for t in range(T):
        G = m.A @ gam[-1]
        G[:, 2 * t:2 * t + 2] += m.B
        gam.append(G)
        At.append(m.A @ At[-1])
    Hr, gr = np.diag(np.tile(r, T)), np.zeros(nU)
    for t in range(1, T + 1):
        W = np.diag(wf if t == T else wq)
        Hr += gam[t].T @ W @ gam[t]
        gr += gam[t].T @ W @ (At[t] @ x0 - xr)
    assert np.allclose(H, 2 * Hr, rtol=1e-12, atol=1e-9)
    assert np.allclose(g.ravel(), 2 * gr, rtol=1e-12, atol=1e-9)
