"""A neighbour's silence is evidence only where its rays pass: cell by cell, all of the cell.

region_for_area judges a victim area on a grid of cells. A cell whose centre j's rays
passed may still hold, in a corner, a real obstacle that j has no area for (its returns
pruned, or too few): only a cell wholly in j's free space and wholly inside I_j minus
blind_j may leave the region (docs/coverage-issue9.md, closed-control-pra-cross-0.8).

KNOWN GAP, not fixed: cell_evidence judges cell centres. Judging whole cells (fe61678,
reverted) closes it but costs the closed loop its goal in 2 of 6 scenes; the test is a
strict xfail until a tighter sound rule lands (it must start passing then).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from proto.scan import SensorModel
from services.fdii.neighbour import NeighbourData
from services.fdii.unsafe_region import region_for_area, view_polygons
from services.fdii.visibility import FreeSpace, in_free_space, margin_for
from services.perception.geometry import halfplanes, oriented_rectangle, points_in_convex
from services.perception.occupied_area import Area

K = 3.0


@pytest.mark.xfail(strict=True, reason="cell_evidence judges cell centres (docs/coverage-issue9.md)")
@settings(max_examples=80, deadline=None, derandomize=True)
# a known counterexample (one point of the area that j never saw leaves the region), so the
# strict xfail does not depend on the search finding one
@example(cx=13.518, cy=-3.573, length=3.301, width=2.119, yaw=-0.513, view=38.679, near=2.106, depth=0.95,
         sig_pos=0.006, verdict="REAL", seed=5020)
@given(cx=st.floats(4.0, 30.0), cy=st.floats(-15.0, 15.0), length=st.floats(0.5, 12.0), width=st.floats(0.5, 6.0),
       yaw=st.floats(-3.2, 3.2), view=st.floats(5.0, 40.0), near=st.floats(0.5, 4.0), depth=st.floats(0.0, 1.0),
       sig_pos=st.floats(0.0, 0.2), verdict=st.sampled_from(["REAL", "FAKE"]), seed=st.integers(0, 10_000))
def test_every_point_j_has_no_evidence_on_stays(cx, cy, length, width, yaw, view, near, depth, sig_pos, verdict, seed):
    rng = np.random.default_rng(seed)
    s = SensorModel(np.deg2rad(np.linspace(10.0, -30.0, 16)), -math.pi, 2 * math.pi / 900, 900, 60.0, 0.03,
                    sig_pos, math.radians(0.05))
    xyz = np.array([0.0, 0.0, 1.8])
    # j's rays passed free to a random depth per column (a ragged edge through the area)
    free_m = np.minimum(view, np.hypot(cx, cy) * (0.6 + 0.8 * depth * rng.uniform(0.0, 1.0, s.columns)))
    fs = FreeSpace(xyz, 0.0, s, free_m, np.full(s.columns, np.inf), near, view)
    nb = NeighbourData("B", s, xyz, {}, [], [], fs, 0)  # j has no area at all here
    poly = oriented_rectangle(np.array([cx, cy]), length, width, yaw)
    a, b = halfplanes(poly)
    area = Area(poly, a, b, "A", "obstacle", 0, 0.1)
    views = {"B": view_polygons(nb, 32, K)}
    pieces, _ = region_for_area(area, verdict, [nb], views, 0.25, K)
    u, v = rng.uniform(-0.5, 0.5, 800), rng.uniform(-0.5, 0.5, 800)
    c, s_ = math.cos(yaw), math.sin(yaw)
    q = np.column_stack([cx + u * length * c - v * width * s_, cy + u * length * s_ + v * width * c])
    d = np.hypot(q[:, 0], q[:, 1])
    silent = ~in_free_space(fs, q, margin_for(s, d, K))
    held = np.zeros(q.shape[0], dtype=bool)
    for p in pieces:
        held |= points_in_convex(q, p.polygon_m, 1e-9)
    assert held[silent].all(), int((silent & ~held).sum())
