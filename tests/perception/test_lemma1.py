"""Lemma 1 (under the paper's resolution assumption): U = hull(P(O^b_k) cup O^p_k) inflated by zeta_h contains any visible convex obstacle's footprint."""

import math

import numpy as np
from hypothesis import assume, given, settings, strategies as st

from proto.scan import Pose
from services.perception import PerceptionConfig, occupied_area, perceive
from services.perception.geometry import oriented_rectangle, points_in_convex, regular_polygon

from .scenes import box, cast, cylinder, ground, sensor

S = sensor(32, 1024)


@settings(max_examples=25, deadline=None)
@given(kind=st.sampled_from(["cylinder", "box"]), dist=st.floats(4.0, 25.0), bearing=st.floats(-math.pi, math.pi),
       size=st.floats(0.2, 2.0), aspect=st.floats(1.0, 2.5), height=st.floats(0.6, 3.0),
       yaw=st.floats(-math.pi, math.pi), sensor_yaw=st.floats(-math.pi, math.pi), seed=st.integers(0, 2**16))
def test_occupied_area_contains_footprint(kind, dist, bearing, size, aspect, height, yaw, sensor_yaw, seed):
    # the paper's resolution assumption: every visible point is within zeta_r of a sample;
    # with beams d * dEl apart vertically, the obstacle above zeta_z must span two of them
    far = dist + size * aspect
    assume(far * S.elevation_step_rad <= 0.5 * (height - PerceptionConfig().zeta_z_m))
    rng = np.random.default_rng(seed)
    sx, sy, sz = 3.0, -2.0, 1.8
    x, y = sx + dist * math.cos(bearing), sy + dist * math.sin(bearing)
    if kind == "cylinder":
        mesh, fp = cylinder(x, y, size / 2, height), regular_polygon(np.array([x, y]), size / 2, 48)
    else:
        mesh, fp = box(x, y, size * aspect, size, height, yaw), oriented_rectangle(np.array([x, y]), size * aspect, size, yaw)
    ranges = cast([ground(), mesh], S, (sx, sy, sz), sensor_yaw, rng)
    p = perceive(ranges, None, S, Pose(sx, sy, sz, sensor_yaw), None, PerceptionConfig())
    pts = p.points_m
    assume(pts.shape[0] > 0)
    u = occupied_area(pts, np.array([sx, sy, sz]), S, "A", "obstacle", 0, 3.0)
    assert points_in_convex(fp, u.polygon_m, 1e-9).all()
