"""Lemma 2 only in I_A cap I_j: a victim point beyond j's range for every pose within the
bounds is no view of j, even where j's (inflated) occupied area reaches past its range."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii.neighbour import NeighbourData
from services.fdii.scan_match import Subject, scan_match, scan_match_many, victim_tolerance
from services.fdii.visibility import FreeSpace, margin_for
from services.perception.geometry import halfplanes
from services.perception.occupied_area import Area

K = 3.0


def _sensor(max_range: float, sig_pos: float, sig_yaw: float) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(10.0, -30.0, 16)), -math.pi, 2 * math.pi / 1800, 1800, max_range,
                       0.03, sig_pos, sig_yaw)


def _neighbour(s: SensorModel, half_m: float) -> NeighbourData:
    """j at the origin whose only area is a square of half side ``half_m`` around it (a
    shadow inflated past its range), with no free space at all."""
    sq = np.array([[-half_m, -half_m], [half_m, -half_m], [half_m, half_m], [-half_m, half_m]])
    a, b = halfplanes(sq)
    area = Area(sq, a, b, "B", "residual", 0, 0.0)
    xyz = np.array([0.0, 0.0, 1.8])
    fs = FreeSpace(xyz, 0.0, s, np.zeros(s.columns), np.full(s.columns, np.inf), 0.0, 0.0)
    return NeighbourData("B", s, xyz, {}, [area], [], fs, 0)


@settings(max_examples=60, deadline=None)
@given(st.floats(20.0, 80.0), st.floats(0.0, 0.3), st.floats(0.0, math.radians(0.3)), st.floats(0.01, 5.0),
       st.floats(-math.pi, math.pi))
def test_points_beyond_range_are_unknown_not_inside(max_range: float, sig_pos: float, sig_yaw: float,
                                                    beyond: float, bearing: float) -> None:
    s = _sensor(max_range, sig_pos, sig_yaw)
    nb = _neighbour(s, 10.0 * max_range)
    victim_xyz = np.array([0.0, 5.0, 1.8])
    u = np.array([math.cos(bearing), math.sin(bearing)])
    # the victim's bound and j's margin at the point, then put it that much (+ beyond) past the range
    probe = np.array([[*(u * max_range), 0.8]])
    m = float(margin_for(s, np.array([max_range]), K)[0] + victim_tolerance(probe, victim_xyz, s, K)[0])
    d = max_range + 2.0 * m + beyond
    pts = np.array([[*(u * d), 0.8], [*(u * (d + 0.3)), 1.0], [*(u * (d + 0.6)), 0.5]])
    for ev in (scan_match(pts, nb, nb.areas, victim_xyz, s, K),
               scan_match_many([Subject(pts, nb.areas)], nb, victim_xyz, s, K)[0]):
        assert ev.inside == 0 and ev.outside == 0 and ev.unknown == 3
    # well within the range the same area holds them: inside
    near = pts.copy()
    near[:, :2] *= 0.5 * max_range / d
    assert scan_match(near, nb, nb.areas, victim_xyz, s, K).inside == 3
