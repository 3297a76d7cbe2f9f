"""Where the victim has no view, a neighbour's occupied area stays unsafe (docs/coverage-issue9.md).

Theorem 1 covers an obstacle in I_A cap I_j. An obstacle the victim has no returns on
(occluded, below its beams, beyond its range) is in no U_Ak, so (cup_k U_Ak) cap (cup_m U_jm)
cannot hold it; what the victim knows there is only the neighbour's U_jm, and no evidence
never removes an obstacle. Free space (the victim's or any neighbour's rays passing) does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii import FdiiConfig
from services.fdii import pipeline as P
from services.fdii.neighbour import NeighbourData, prepare_neighbours
from services.fdii.unsafe_region import cleared_by_free_space, reported_pieces
from services.fdii.visibility import FreeSpace, in_free_space, margin_for
from services.perception import perceive
from services.perception.geometry import convex_hull, halfplanes, oriented_rectangle, points_in_convex
from services.perception.occupied_area import Area

from .harness_scenes import covered, fdii_for, frames, scenario, view_of

K = 3.0


def _sensor(sig_pos: float = 0.0, sig_yaw: float = 0.0) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, 16)), -math.pi, 2 * math.pi / 1800, 1800, 60.0,
                       0.03, sig_pos, sig_yaw)


def _area(poly: np.ndarray, tag: str = "residual") -> Area:
    a, b = halfplanes(poly)
    return Area(poly, a, b, "B", tag, 0, 0.1)


def _free(xyz: np.ndarray, s: SensorModel, free_m: np.ndarray, view_m: float, near_m: float = 2.0) -> FreeSpace:
    return FreeSpace(np.asarray(xyz, float), 0.0, s, free_m, np.full(s.columns, np.inf), near_m, view_m)


def _nb(areas: list[Area], s: SensorModel) -> NeighbourData:
    xyz = np.array([100.0, 100.0, 1.8])
    return NeighbourData("B", s, xyz, {}, areas, [], _free(xyz, s, np.zeros(s.columns), 0.0), 0)


def _in_pieces(q: np.ndarray, pieces) -> np.ndarray:  # noqa: ANN001
    m = np.zeros(q.shape[0], dtype=bool)
    for p in pieces:
        m |= points_in_convex(q, p.polygon_m, 1e-9)
    return m


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(5.0, 40.0), cy=st.floats(-20.0, 20.0), w=st.floats(0.5, 12.0), h=st.floats(0.5, 12.0),
       view=st.floats(0.0, 45.0), cut=st.floats(0.0, 1.0), sig_pos=st.floats(0.0, 0.3),
       sig_yaw=st.floats(0.0, math.radians(0.3)), seed=st.integers(0, 10_000))
def test_no_evidence_never_removes_a_point_of_a_neighbours_area(cx, cy, w, h, view, cut, sig_pos, sig_yaw, seed):
    """Every point of U_jm that is in no free space (with its own margin), in no victim area
    and off the victim's footprint lies in a ``neighbour`` piece; every piece lies in U_jm."""
    rng = np.random.default_rng(seed)
    s = _sensor(sig_pos, sig_yaw)
    poly = convex_hull(np.column_stack([cx + w * rng.uniform(-0.5, 0.5, 10), cy + h * rng.uniform(-0.5, 0.5, 10)]))
    assume(poly.shape[0] >= 3)
    # the victim at the origin: its rays passed free to a random depth per column
    free_m = np.minimum(rng.uniform(0.0, 1.0, s.columns) ** cut * 60.0, view)
    fs = _free(np.array([0.0, 0.0, 1.8]), s, free_m, view)
    # a victim area somewhere near U_jm, and the victim's footprint at the origin
    held = _area(oriented_rectangle(np.array([cx + rng.uniform(-3, 3), cy + rng.uniform(-3, 3)]), 3.0, 2.0, 0.4))
    own = oriented_rectangle(np.zeros(2), 4.5, 1.9, 0.0)
    pieces = reported_pieces([_nb([_area(poly)], s)], [fs], [held], own, 0.25, K)
    assert all(p.source == "neighbour" for p in pieces)
    q = np.column_stack([cx + w * rng.uniform(-0.5, 0.5, 600), cy + h * rng.uniform(-0.5, 0.5, 600)])
    q = q[points_in_convex(q, poly)]
    d = np.hypot(q[:, 0], q[:, 1])
    unseen = ~in_free_space(fs, q, margin_for(s, d, K)) & ~points_in_convex(q, held.polygon_m) \
        & ~points_in_convex(q, own)
    assert _in_pieces(q[unseen], pieces).all()
    for p in pieces:
        assert points_in_convex(p.polygon_m, poly, 1e-6).all()


def test_without_any_evidence_the_neighbours_area_stays_whole():
    s = _sensor()
    poly = np.array([[10.0, 0.0], [14.0, 0.0], [14.0, 3.0], [10.0, 3.0]])
    fs = _free(np.zeros(3), s, np.zeros(s.columns), 0.0)
    pieces = reported_pieces([_nb([_area(poly)], s)], [fs], [], None, 0.25, K)
    assert len(pieces) == 1 and np.array_equal(pieces[0].polygon_m, poly)
    # a body area of j (a reported vehicle) is explained by its report: not a piece
    nb = NeighbourData("B", s, np.array([100.0, 100.0, 1.8]), {}, [], [_area(poly, "body")], fs, 0)
    assert reported_pieces([nb], [fs], [], None, 0.25, K) == []


def test_where_the_victims_rays_passed_the_area_is_removed():
    """All of U_jm inside the victim's free space: nothing is reported."""
    s = _sensor()
    poly = np.array([[6.0, -1.0], [9.0, -1.0], [9.0, 1.0], [6.0, 1.0]])
    fs = _free(np.zeros(3), s, np.full(s.columns, 30.0), 30.0)
    assert reported_pieces([_nb([_area(poly)], s)], [fs], [], None, 0.25, K) == []


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-10.0, 10.0), y=st.floats(-10.0, 10.0), step=st.floats(0.05, 2.0), free=st.floats(0.0, 40.0),
       sig_pos=st.floats(0.0, 0.3), seed=st.integers(0, 10_000))
def test_a_cleared_cell_is_wholly_in_the_free_space(x, y, step, free, sig_pos, seed):
    """cleared_by_free_space: every point of a cleared cell passes in_free_space itself."""
    rng = np.random.default_rng(seed)
    s = _sensor(sig_pos, math.radians(0.1))
    fs = _free(np.zeros(3), s, rng.uniform(0.0, free, s.columns), free, 1.0)
    c = np.array([[x, y]])
    r = np.array([0.7072 * step])
    if not cleared_by_free_space(c, r, fs, K)[0]:
        return
    q = c + rng.uniform(-0.5, 0.5, (300, 2)) * step
    assert in_free_space(fs, q, margin_for(s, np.hypot(q[:, 0], q[:, 1]), K)).all()


def test_no_piece_reaches_over_the_victims_own_footprint():
    s = _sensor()
    poly = np.array([[-6.0, -1.0], [6.0, -1.0], [6.0, 1.5], [-6.0, 1.5]])  # j's shadow over the victim
    own = oriented_rectangle(np.zeros(2), 4.5, 1.9, 0.0)
    fs = _free(np.zeros(3), s, np.zeros(s.columns), 0.0)
    pieces = reported_pieces([_nb([_area(poly)], s)], [fs], [], own, 0.25, K)
    inner = oriented_rectangle(np.zeros(2), 4.4, 1.8, 0.0)
    assert pieces and not _in_pieces(inner, pieces).any()
    assert _in_pieces(np.array([[-5.5, 0.0], [5.5, 0.0], [0.0, 1.3]]), pieces).all()


def _low_box_ahead(x: float, y: float, height: float, yaw: float):
    """The paper's attack-free street (A at x = -54.34, B 20 m ahead), a low box beyond B
    that A's 16 beams give no return above zeta^z (A has no view of it) and B sees."""
    obstacles = [{"id": "box1", "kind": "box", "position": [x, y], "size": [1.5, 0.8, height], "yaw": yaw}]
    return scenario("attack_free", obstacles=obstacles, expect={})


@pytest.mark.parametrize("x, y, height, yaw, seed", [(-20.0, 133.5, 0.6, 0.3, 7), (-18.0, 140.5, 0.55, -1.0, 7),
                                                    (-16.0, 133.5, 0.55, -1.0, 3), (-15.0, 140.5, 0.6, 0.3, 11)])
def test_an_obstacle_a_neighbour_sees_in_the_victims_blind_area_is_unsafe(x, y, height, yaw, seed):
    """Near the kerb (off B's body shadow from A) and 35-40 m ahead of A."""
    truth, lidar, sim = next(frames(_low_box_ahead(x, y, height, yaw), seed))
    fp = truth.footprints["box1"]
    a, b = view_of(lidar["A"]), view_of(lidar["B"])
    pc = FdiiConfig().perception
    kbs = P._known_bodies(a, [b])
    others = [k for k in kbs if k.vehicle_id != "A"]
    p = perceive(a.ranges_m, a.extra_points_m, a.sensor, a.pose, sim.sim_map, pc, a.body_pose, a.body, others)
    va = P.victim_areas(p, "A", others, pc.k_sigma, pc.cluster_cell_m, sim.sim_map)
    # A has no view: no area of A meets the box (Theorem 1 does not apply) ...
    assert not any(points_in_convex(fp, v.polygon_m).any() for v in va.all)
    # ... and B's areas hold it (Lemma 1 for B)
    nbs = prepare_neighbours([b], p, [v.polygon_m for v in [*va.boxes, *va.residual, *va.shadows, *va.clutter]],
                             sim.sim_map, kbs, pc)
    held = np.zeros(len(fp), dtype=bool)
    for u in [*nbs[0].box_areas.values(), *nbs[0].residual_areas]:
        held |= points_in_convex(fp, u.polygon_m)
    assert held.all()
    rep = fdii_for(lidar, "A", sim)
    assert covered(rep, fp)
    assert any(u.source == "neighbour" for u in rep.unsafe_region)
    # and never over A itself
    me = np.array([a.pose.x_m, a.pose.y_m])
    assert not any((me @ u.a_l.T + u.b_l).max() <= 0 for u in rep.unsafe_region)


def _nb_with_returns(areas: list[Area], s: SensorModel, returns_xy: np.ndarray) -> NeighbourData:
    xyz = np.array([100.0, 100.0, 1.8])
    return NeighbourData("B", s, xyz, {}, areas, [], _free(xyz, s, np.zeros(s.columns), 0.0), 0,
                         np.asarray(returns_xy, float))


def test_an_area_of_an_obstacle_the_victim_sees_is_left_to_theorem_1():
    """j's returns all inside a victim area (the victim saw the obstacle or has it in its own
    shadow): j's area adds no piece, but for the part beyond the victim's range; one return
    outside every victim area and j's area is reported again."""
    s = _sensor()
    u = np.array([[10.0, -1.0], [30.0, -1.0], [30.0, 1.0], [10.0, 1.0]])  # j's area, shadow to x = 30
    held = _area(np.array([[9.0, -2.0], [13.0, -2.0], [13.0, 2.0], [9.0, 2.0]]))  # the victim's U_Ak
    fs = _free(np.zeros(3), s, np.zeros(s.columns), 0.0)
    inside = np.array([[11.0, 0.0], [11.5, 0.5], [12.0, -0.4]])
    pieces = reported_pieces([_nb_with_returns([_area(u)], s, inside)], [fs], [held], None, 0.25, K,
                             (np.zeros(2), 25.0))
    assert pieces and all(np.hypot(p.polygon_m[:, 0], p.polygon_m[:, 1]).max() > 24.0 for p in pieces)
    assert not _in_pieces(np.array([[20.0, 0.0], [14.0, 0.5]]), pieces).any()
    assert _in_pieces(np.array([[27.0, 0.0], [29.5, 0.9]]), pieces).all()
    outside = np.concatenate([inside, [[14.0, 0.2]]])
    pieces = reported_pieces([_nb_with_returns([_area(u)], s, outside)], [fs], [held], None, 0.25, K,
                             (np.zeros(2), 25.0))
    assert _in_pieces(np.array([[20.0, 0.0], [14.0, 0.5], [27.0, 0.0]]), pieces).all()
