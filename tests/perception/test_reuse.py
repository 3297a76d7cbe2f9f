"""same_explanation: a perception stands for perceive() with newer bodies exactly when they
explain the same points (then everything after the body step is the same)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.scan import Pose
from services.bench.e2e import street_scenario
from services.perception import PerceptionConfig, perceive
from services.perception.bodies import KnownBody
from services.perception.reuse import same_explanation
from sim_harness.engine import Simulation

CFG = PerceptionConfig()


@pytest.fixture(scope="module")
def frame():
    sc = street_scenario(3, 1.0)
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    while not sim.done:
        ob = sim.observe()
        if ob.lidar:
            return sim.sim_map, ob.lidar
        sim.step({})
    raise AssertionError("no frame")


def _body(m, dx=0.0, dy=0.0, dyaw=0.0) -> KnownBody:  # noqa: ANN001
    bp = m.body_pose
    return KnownBody(m.vehicle_id, Pose(bp.x_m + dx, bp.y_m + dy, 0.0, bp.yaw_rad + dyaw), m.body)


def _perceive(smap, a, bodies):  # noqa: ANN001
    return perceive(a.ranges_m, a.extra_points_m, a.sensor, a.pose, smap, CFG, a.body_pose, a.body, bodies)


def _same(p, q) -> bool:  # noqa: ANN001
    def key(x):  # noqa: ANN001, ANN202
        return ([(b.vehicle_id, b.indices.tobytes(), b.footprint_m.tobytes()) for b in x.bodies],
                [(b.indices.tobytes(), b.footprint_m.tobytes(), b.size_m.tobytes()) for b in x.boxes],
                [c.tobytes() for c in x.residual_clusters], x.clutter_idx.tobytes())
    return key(p) == key(q)


def test_the_bodies_it_was_perceived_with_explain_the_same(frame) -> None:
    smap, lidar = frame
    bodies = [_body(lidar["B"]), _body(lidar["C"])]
    p = _perceive(smap, lidar["A"], bodies)
    assert p.bodies, "B's car is in A's scan"
    assert same_explanation(p, bodies, CFG)
    assert not same_explanation(p, [_body(lidar["B"], dx=3.0), _body(lidar["C"])], CFG)
    assert not same_explanation(p, [_body(lidar["C"]), _body(lidar["B"])][:1], CFG)   # B no longer reports


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-0.05, 0.05), st.booleans())
def test_same_explanation_iff_perceive_gives_the_same_perception(frame, dx, dy, dyaw, swap) -> None:
    smap, lidar = frame
    old = [_body(lidar["B"]), _body(lidar["C"])]
    p = _perceive(smap, lidar["A"], old)
    new = [_body(lidar["B"], dx, dy, dyaw), _body(lidar["C"])]
    if swap:
        new.reverse()
    q = _perceive(smap, lidar["A"], new)
    assert same_explanation(p, new, CFG) == _same(p, q)
