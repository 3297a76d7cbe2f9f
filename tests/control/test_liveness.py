"""Liveness fixes: recovery inside the inflated margin (jittering FDII polygons) and the
visibility-graph reference (a face square to the start-goal line), paper eq. 5."""

from __future__ import annotations

import numpy as np

from services.control import MpcConfig, SafeController, double_integrator
from services.control import polygons as poly
from services.control.reference import VisibilityPlanner

START, GOAL = np.array([-14.34, 137.05]), np.array([-5.00, 135.25])
PAPER_POLY = poly.regular_polygon((-9.5, 136.2), 1.0, 14, np.deg2rad(13.79))


def _run(ctrl, x, polys_at, goal, steps):
    """(reached, min over steps of segment clearance - ego radius, degraded steps, reasons)."""
    model, r = double_integrator(), ctrl.config.ego_radius_m
    clear, degraded, reasons = np.inf, 0, []
    for k in range(steps):
        polys = polys_at(k)
        res = ctrl.step(x, polys, goal)
        degraded += res.degraded
        reasons.append(res.reason)
        xn = model.f(x, res.u)
        clear = min(clear, min(poly.segment_distance(x[:2], xn[:2], v) for v in polys) - r)
        x = xn
        if np.linalg.norm(x[:2] - goal) < 0.05:
            return True, clear, degraded, reasons
    return False, clear, degraded, reasons


def test_jittering_polygon_inside_margin_recovers():
    """FDII's polygon shifts by a few cm between frames; the car starts 5 mm inside the
    inflated margin: no braking deadlock, the DCBF recovery, goal reached, raw polygon out."""
    rng = np.random.default_rng(3)
    ctrl = SafeController(MpcConfig(horizon=20, prebuild=False))
    a, b = poly.half_planes(PAPER_POLY)
    s = np.array([-9.5, 136.2]) + (2.0 - 0.005) * np.array([0.0, 1.0])
    depth = -float(poly.hbar(a, poly.inflate(b, 1.0), s))
    assert 0 < depth < 0.05
    first = ctrl.step(np.r_[s, 0, 0], [PAPER_POLY], GOAL)
    assert not first.degraded and first.reason.startswith("recovering")
    shifts = rng.uniform(-0.03, 0.03, size=(2000, 2))
    ok, clear, degraded, reasons = _run(ctrl, np.r_[s, 0, 0],
                                        lambda k: [PAPER_POLY + shifts[k // 3]], GOAL, 1500)
    # a 3 cm jump toward the car at 2 m/s and 4 cm clearance can make the DCBF (relative
    # degree 2) infeasible for a step: that brakes once, honestly; it never deadlocks
    assert ok and degraded <= 3, [r for r in reasons if r][:5]
    assert clear >= -depth - 0.06          # never deeper than start depth + jitter; raw never hit


def test_at_rest_deep_in_margin_holds_depth_then_leaves():
    """At rest a few cm inside the margin the exact recovery gamma |hbar| per step is infeasible for
    the double integrator; the controller holds the depth (no braking deadlock) and leaves."""
    ctrl = SafeController(MpcConfig(horizon=20, prebuild=False))
    s = np.array([-9.5, 136.2]) + (2.0 - 0.03) * np.array([0.0, 1.0])
    a, b = poly.half_planes(PAPER_POLY)
    depth = -float(poly.hbar(a, poly.inflate(b, 1.0), s))
    assert 0.03 <= depth < 1.0
    ok, clear, degraded, reasons = _run(ctrl, np.r_[s, 0, 0], lambda k: [PAPER_POLY], GOAL, 1500)
    assert ok and degraded == 0
    assert reasons[0].startswith("recovering") and "depth held" in reasons[0]
    assert clear >= -depth - 1e-9


def test_square_face_needs_the_reference_layer():
    """A face square to the start-goal line stalls a goal-only CBF-MPC; the waypoint fixes it."""
    sq = np.array([[-10.0, -1.0], [-8.0, -1.0], [-8.0, 1.0], [-10.0, 1.0]]) + [0.0, 136.2]
    start, goal = np.array([-14.0, 136.2]), np.array([-4.0, 136.2])
    on = SafeController(MpcConfig(horizon=10, prebuild=False))
    ok, clear, degraded, _ = _run(on, np.r_[start, 0, 0], lambda k: [sq], goal, 1500)
    assert ok and degraded == 0 and clear >= -1e-9
    off = SafeController(MpcConfig(horizon=10, prebuild=False, reference_planner=False))
    ok_off, clear_off, _, _ = _run(off, np.r_[start, 0, 0], lambda k: [sq], goal, 600)
    assert not ok_off and clear_off >= -1e-9       # safe but stuck: the deadlock


def test_visibility_planner_waypoint():
    a, b = poly.half_planes(np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]))
    A, B, counts = a[None], b[None], np.array([4])
    pl = VisibilityPlanner(clearance_m=0.1, switch_m=0.0)
    s0, goal = np.array([-3.0, 0.2]), np.array([3.0, 0.0])
    wp, detour = pl.reference(s0, goal, A, B, counts, A @ s0 + B)
    assert detour and np.allclose(np.abs(wp), [1.1, 1.1])       # the nearer corner, clearance 0.1
    assert wp[1] > 0                                            # start is above the axis
    s1 = np.array([-3.0, 2.0])
    wp, detour = pl.reference(s1, np.array([3.0, 2.0]), A, B, counts, A @ s1 + B)
    assert not detour and np.allclose(wp, [3.0, 2.0])           # straight line free: the goal


def test_paper_control_scene_closed_loop_reaches_goal():
    """The in-process paper control scene (FDII polygons, sensor noise): goal within 0.05 m,
    no collision, and the footprint outside every polygon FDII sent on the continuous segments.
    The scene file runs 14 s (the identity weights of eq. 5 approach exponentially)."""
    from services.control import mpc as mpc_mod
    from services.inprocess import run_inprocess
    from sim_harness.scenario import load_scenario

    seen = []
    orig = mpc_mod.SafeController.step

    def spy(self, x, polygons, reference, moving=None, age_s=0.0):
        res = orig(self, x, polygons, reference, moving, age_s)
        seen.append((np.array(x, dtype=float), [np.array(v) for v in polygons],
                     self.config.ego_radius_m, res.degraded))
        return res

    mpc_mod.SafeController.step = spy
    try:
        scn = load_scenario("scenarios/paper/control.yaml")
        r = run_inprocess(scn)
    finally:
        mpc_mod.SafeController.step = orig
    tr = np.array(r.trajectories["A"])
    assert np.min(np.linalg.norm(tr[:, :2] - GOAL, axis=1)) < 0.05
    assert not r.collisions
    clear = min(poly.segment_distance(x0[:2], x1[:2], v) - rad
                for (x0, polys, rad, _), (x1, *_r) in zip(seen, seen[1:]) for v in polys)
    assert clear >= -1e-9
    assert sum(d for *_r, d in seen) <= 5             # a polygon jumping at 2 m/s may brake
