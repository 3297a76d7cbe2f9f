"""Lemma 2 per relative pose (services.fdii.pose_hypotheses) under a stated pose error.

- soundness (hypothesis): for a real obstacle, with both vehicles' believed poses off by
  any error within the stated 3-sigma bounds, the per-pose counts never call it fake (no
  FAKE box, no PRA1 / PRA2 cluster), and they bound the counts j gives at the *true*
  relative pose: outside at most, inside at least (the claim of the module);
- power: a fake beside a real obstacle, with a pose error that the per-point test must
  allow in full, is NEO (before: the 1.2 m bound put the fake's points in the real
  obstacle's area and the box read REAL);
- a per-pose count's contradiction: a neighbour whose per-point counts see the surface of a
  box blocks a fake read from another neighbour's per-pose counts.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import Pose
from services.fdii import FdiiConfig, NeighbourView, run_fdii
from services.fdii.config import FdiiConfig as _Cfg
from services.fdii.decision import box_outcome, decide_box, residual_outcome
from services.fdii.neighbour import prepare_neighbours
from services.fdii.pipeline import exact_view
from services.fdii.pose_hypotheses import _cells, joint_evidence, shift_bound
from services.fdii.scan_match import MatchEvidence, Subject, scan_match
from services.perception import perceive
from services.perception.observation import observe_above

from tests.perception.scenes import box, cast, cylinder, ground, sensor

SIGMA_POS = 0.2
SIGMA_YAW = math.radians(0.2)
K = 3.0


def _stated(s):  # noqa: ANN001, ANN202
    return replace(s, pose_position_stddev_m=SIGMA_POS, pose_yaw_stddev_rad=SIGMA_YAW)


def _err(r: float, ang: float, yaw: float) -> tuple[float, float, float]:
    """A pose error within the 3-sigma bounds: radial r (<= 1) of k sigma, yaw (<= 1) of k sigma."""
    return (r * K * SIGMA_POS * math.cos(ang), r * K * SIGMA_POS * math.sin(ang), yaw * K * SIGMA_YAW)


def _views(meshes_a, meshes_j, a_true, j_true, e_a, e_j, seed: int):  # noqa: ANN001, ANN202
    """The victim's and j's NeighbourViews: scans cast from the true poses, the believed
    (shared) poses off by e_a / e_j, the stated sigmas in the sensors."""
    s = sensor(32, 1024, 60.0, 0.06)
    rng = np.random.default_rng(seed)
    r_a = cast(meshes_a, s, a_true[:3], a_true[3], rng)
    r_j = cast(meshes_j, s, j_true[:3], j_true[3], rng)
    st_s = _stated(s)
    pa = Pose(a_true[0] + e_a[0], a_true[1] + e_a[1], a_true[2], a_true[3] + e_a[2])
    pj = Pose(j_true[0] + e_j[0], j_true[1] + e_j[1], j_true[2], j_true[3] + e_j[2])
    return NeighbourView("A", r_a, st_s, pa), NeighbourView("B", r_j, st_s, pj)


def _victim_points(v: NeighbourView) -> np.ndarray:
    return observe_above(v.ranges_m, v.extra_points_m, v.sensor, v.pose, 0.2).points_m


def _true_frame_view(v: NeighbourView, a_true, a_believed: Pose) -> NeighbourView:  # noqa: ANN001
    """j's view moved by the rigid motion that takes the victim's true pose to its believed
    one: j's data at the true *relative* pose in the victim's believed frame."""
    dth = a_believed.yaw_rad - a_true[3]
    c, s = math.cos(dth), math.sin(dth)
    x, y = v.pose.x_m - a_true[0], v.pose.y_m - a_true[1]
    return replace(v, pose=Pose(a_believed.x_m + c * x - s * y, a_believed.y_m + s * x + c * y, v.pose.z_m,
                                v.pose.yaw_rad + dth))


def _pair(va: NeighbourView, vj: NeighbourView, a_true, j_true, x: float, half_m: float, pc):  # noqa: ANN001, ANN202
    """The victim's perception and j's data three ways for an ROI of +-``half_m`` around x: as
    the scan match gets it (stated bounds), exact in j's frame (the per-pose tests), and at
    the true relative pose (what the bounds must hold); plus the victim's exact sensor."""
    p = perceive(va.ranges_m, va.extra_points_m, va.sensor, va.pose, None, pc)
    roi = [np.array([[x - half_m, -half_m], [x + half_m, -half_m], [x + half_m, half_m], [x - half_m, half_m]])]
    nb, = prepare_neighbours([vj], p, roi, None, [], pc)
    nb0, = prepare_neighbours([exact_view(vj)], p, roi, None, [], pc)
    vt = _true_frame_view(replace(exact_view(vj), pose=Pose(*j_true[:3], j_true[3])), a_true, va.pose)
    nbt, = prepare_neighbours([vt], p, roi, None, [], pc)
    return p, nb, nb0, nbt, replace(va.sensor, pose_position_stddev_m=0.0, pose_yaw_stddev_rad=0.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-4.0, -2.2), st.floats(0.3, 0.9), st.floats(10.0, 18.0), st.floats(-0.8, 0.8), st.floats(18.0, 34.0),
       st.floats(0.0, 1.0), st.floats(0.0, 2 * math.pi), st.floats(-1.0, 1.0),
       st.floats(0.0, 1.0), st.floats(0.0, 2 * math.pi), st.floats(-1.0, 1.0), st.booleans())
def test_per_pose_counts_bound_the_true_relative_pose(car_y, fake_r, x, fake_y, j_x, ra, aa, ya, rj, aj, yj, as_box):
    """A parked box (real, seen by both) and beside it a fake cylinder (in the victim's scan
    only), both vehicles' believed poses off by errors within the stated 3-sigma bounds.
    Per relative pose: the real box is never FAKE / PRA1 / PRA2, and for both subjects the
    outside count is at most, the inside count at least, what j gives at the true relative
    pose with no pose bound (j's data moved to where it truly is in the victim's believed
    frame)."""
    car = box(x, car_y, 4.2, 1.8, 1.5, 0.0)
    fake = cylinder(x, fake_y, fake_r, 1.5)
    a_true = (0.0, 0.0, 1.8, 0.0)
    j_true = (j_x, 1.0, 1.8, math.pi)
    e_a, e_j = _err(ra, aa, ya), _err(rj, aj, yj)
    va, vj = _views([ground(), car, fake], [ground(), car], a_true, j_true, e_a, e_j, seed=int(x * 1000) % 97)
    true_pts = observe_above(va.ranges_m, va.extra_points_m, va.sensor, Pose(*a_true), 0.2).points_m
    pts_all = _victim_points(va)
    assert pts_all.shape == true_pts.shape
    on_fake = np.hypot(true_pts[:, 0] - x, true_pts[:, 1] - fake_y) <= fake_r + 0.1
    on_car = (np.abs(true_pts[:, 0] - x) <= 2.2) & (np.abs(true_pts[:, 1] - car_y) <= 1.0)
    cfg = FdiiConfig()
    pc = cfg.perception
    p, nb, nb0, nbt, exact_a = _pair(va, vj, a_true, j_true, x, 8.0, pc)
    xyz = p.sensor_xyz
    for real, mask in ((False, on_fake), (True, on_car)):
        pts = pts_all[mask]
        if pts.shape[0] < 8:
            continue
        depth = float(np.hypot(*(pts[:, :2].max(axis=0) - pts[:, :2].min(axis=0))))
        per_point = scan_match(pts, nb, nb.areas, xyz, va.sensor, K, depth, as_box, None)
        ev = joint_evidence(Subject(pts, nb0.areas, depth, as_box), per_point, nb0, xyz, va.sensor, vj.sensor, K)
        assert ev.inside + ev.outside <= ev.total and ev.outside >= per_point.outside
        at_true = scan_match(pts, nbt, nbt.areas, xyz, exact_a, K, depth, as_box, None)
        assert ev.outside <= at_true.outside, (real, ev, at_true)
        assert ev.inside >= at_true.inside, (real, ev, at_true)
        if real:
            assert box_outcome(ev, cfg) != "FAKE" if as_box else residual_outcome(ev, cfg) not in ("PRA1", "PRA2")


def _fake_beside_a_car(fake_y: float, car_y: float, j_y: float, e_a, e_j, seed: int = 3):  # noqa: ANN001, ANN202
    """A fake cylinder (r 0.5 m, in the victim's scan only) at x 14 m beside a parked box
    (4.2 x 1.8 x 1.5 m, also at x 14 m) that the neighbour sees; the neighbour at x 24 m,
    looking back past both."""
    car = box(14.0, car_y, 4.2, 1.8, 1.5, 0.0)
    fake = cylinder(14.0, fake_y, 0.5, 1.5)
    a_true = (0.0, 0.0, 1.8, 0.0)
    j_true = (24.0, j_y, 1.8, math.pi)
    return _views([ground(), car, fake], [ground(), car], a_true, j_true, e_a, e_j, seed)


@pytest.mark.parametrize("fake_y,car_y,j_y,e_a,e_j", [
    (0.0, -3.2, -0.5, (0.0, -0.35, 0.0), (0.0, 0.35, 0.0)),
    (0.6, -2.6, -0.5, (0.0, -0.35, 0.0), (0.0, 0.35, 0.0)),
    (0.0, -2.6, 2.0, (0.35, 0.0, 0.0), (-0.35, 0.0, 0.0)),
    (0.0, -2.6, 2.0, (-0.35, 0.0, 0.0), (0.35, 0.0, 0.0))])
def test_a_fake_beside_a_real_obstacle_is_neo_under_pose_error(fake_y, car_y, j_y, e_a, e_j):
    """0.7 m of relative error (within the stated 1.2 m + yaw): per point, every point of the
    fake was within the bound of the car's area or of a column the car stopped (NONE);
    per relative pose some of them are in j's free space under every pose (NEO)."""
    va, vj = _fake_beside_a_car(fake_y, car_y, j_y, e_a, e_j)
    rep = run_fdii(va, [vj], FdiiConfig(), None, 0, 0)
    assert rep.attack_class == "NEO", [(v.subject, v.verdict, v.evidence) for v in rep.verdicts]


def test_a_per_point_surface_view_contradicts_a_per_pose_fake():
    cfg = _Cfg()
    fake_j = MatchEvidence("B", 100, 10, 60, 30)
    per_point_k = MatchEvidence("C", 100, 90, 0, 10, on_surface=80)
    # C's per-pose counts alone would not see the surface (it saw fewer points there) ...
    joint_k = MatchEvidence("C", 100, 20, 0, 80, on_surface=80 * 0, stated=per_point_k)
    assert decide_box([fake_j, MatchEvidence("C", 100, 20, 0, 80)], cfg).verdict == "FAKE"
    # ... its per-point counts do: DISAGREE, the box stays unsafe
    assert decide_box([fake_j, joint_k], cfg).verdict == "DISAGREE"


def test_cells_cover_the_disc():
    rng = np.random.default_rng(0)
    for radius in (0.2, 0.9, 1.6):
        for half in (0.0375, 0.1, 0.3):
            c = _cells(radius, half)
            t = rng.uniform(-1, 1, (2000, 2))
            t = t[np.hypot(*t.T) <= 1.0] * radius
            covered = (np.abs(t[:, None, :] - c[None, :, :]) <= half + 1e-12).all(axis=2).any(axis=1)
            assert covered.all()


def test_shift_bound_is_the_pair_bound():
    s = _stated(sensor())
    pts = np.array([[10.0, 0.0, 1.0], [10.0, 1.0, 1.0]])
    b = shift_bound(pts, np.array([0.0, 0.0, 1.8]), s, np.array([20.0, 0.5, 1.8]), s, K)
    d_a, d_j = math.hypot(10.0, 0.5), 10.0
    assert b.radius_m == pytest.approx(K * (2 * SIGMA_POS + SIGMA_YAW * (d_a + d_j)))
    assert b.rotation_m == pytest.approx(K * 2 * SIGMA_YAW * 0.5)


def test_the_frame_budget_caps_the_work_and_an_empty_budget_keeps_the_per_point_counts(monkeypatch):
    """The per-pose tests cost one shifted copy of the subject per cell test (two with the
    centre's): a frame spends at most FRAME_BUDGET_POINTS of them, and a pair that no longer
    fits keeps its per-point counts (sound: only weaker). The first grid has at most
    MAX_FIRST_CELLS cells, however wide the bound and however near the neighbour."""
    import services.fdii.pose_hypotheses as ph

    for radius in (0.3, 0.7, 1.2, 1.65):
        half = ph.MIN_HALF_M
        first = ph._cells(radius, half)
        while first.shape[0] > ph.MAX_FIRST_CELLS:
            half *= 1.25
            first = ph._cells(radius, half)
        assert first.shape[0] <= ph.MAX_FIRST_CELLS
    spent = []
    real_take = ph.Budget.take

    def take(self, points):  # noqa: ANN001, ANN202
        ok = real_take(self, points)
        spent.append((ok, points, self.left))
        return ok

    monkeypatch.setattr(ph.Budget, "take", take)
    va, vj = _fake_beside_a_car(0.0, -3.2, -0.5, (0.0, -0.35, 0.0), (0.0, 0.35, 0.0))
    assert run_fdii(va, [vj], FdiiConfig(), None, 0, 0).attack_class == "NEO"
    assert spent and sum(p for ok, p, _ in spent if ok) <= ph.FRAME_BUDGET_POINTS
    monkeypatch.setattr(ph, "FRAME_BUDGET_POINTS", 0)     # nothing left: the per-point counts (NONE)
    spent.clear()
    assert run_fdii(va, [vj], FdiiConfig(), None, 0, 0).attack_class == "NONE"
    assert spent and not any(ok for ok, _, _ in spent)


def _bound_violations(trials: int, seed: int = 1) -> tuple[int, int]:
    """(subjects, subjects whose per-pose counts do not bound the counts at the true relative
    pose) over ``trials`` streets of a thin pole and a long box that j sees partly (mixed
    counts at the true pose), both vehicles' poses off by random errors within 3 sigma, each
    subject read as a box and as a residual cluster (a review's harness, made a test)."""
    rng = np.random.default_rng(seed)
    pc = FdiiConfig().perception
    n = bad = 0
    for trial in range(trials):
        x, py, pr, length = rng.uniform(10, 18), rng.uniform(-1.5, 1.5), rng.uniform(0.2, 0.4), rng.uniform(3, 9)
        objs = [ground(), cylinder(x, py, pr, 1.7), box(x + 3, py - 3, length, 0.5, 1.5, rng.uniform(-0.5, 0.5))]
        a_true, j_true = (0.0, 0.0, 1.8, 0.0), (rng.uniform(18, 34), rng.uniform(-3, 3), 1.8, math.pi)
        e_a = _err(rng.uniform(0, 1), rng.uniform(0, 2 * math.pi), rng.uniform(-1, 1))
        e_j = _err(rng.uniform(0, 1), rng.uniform(0, 2 * math.pi), rng.uniform(-1, 1))
        va, vj = _views(objs, objs, a_true, j_true, e_a, e_j, seed=trial)
        true_pts = observe_above(va.ranges_m, va.extra_points_m, va.sensor, Pose(*a_true), 0.2).points_m
        pts_all = _victim_points(va)
        p, nb, nb0, nbt, exact_a = _pair(va, vj, a_true, j_true, x, 10.0, pc)
        masks = [np.hypot(true_pts[:, 0] - x, true_pts[:, 1] - py) <= pr + 0.15,
                 (np.abs(true_pts[:, 0] - (x + 3)) <= length / 2 + 0.6)
                 & (np.abs(true_pts[:, 1] - (py - 3)) <= 0.85 + length / 4)]
        for mask in masks:
            pts = pts_all[mask]
            if pts.shape[0] < 8:
                continue
            depth = float(np.hypot(*(pts[:, :2].max(axis=0) - pts[:, :2].min(axis=0))))
            for as_box in (True, False):
                pp = scan_match(pts, nb, nb.areas, p.sensor_xyz, va.sensor, K, depth, as_box, None)
                ev = joint_evidence(Subject(pts, nb0.areas, depth, as_box), pp, nb0, p.sensor_xyz, va.sensor,
                                    vj.sensor, K)
                at = scan_match(pts, nbt, nbt.areas, p.sensor_xyz, exact_a, K, depth, as_box, None)
                n += 1
                bad += ev.outside > at.outside or ev.inside < at.inside
    return n, bad


def test_the_per_pose_bounds_hold_on_partly_seen_subjects_and_a_broken_grid_is_caught(monkeypatch):
    """The bound claim on subjects with mixed counts at the true pose, where a wrong bound
    shows (the hypothesis test above has its subjects wholly outside or inside). The same
    streets with the cells cut to the one at the origin (no cover of the bound's disc) break
    it: the test can fail."""
    import services.fdii.pose_hypotheses as ph

    n, bad = _bound_violations(8)
    assert n >= 20 and bad == 0
    monkeypatch.setattr(ph, "_cells", lambda radius_m, half_m: np.zeros((1, 2)))
    assert _bound_violations(8)[1] > 0
