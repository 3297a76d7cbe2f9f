"""The victim's reach across the vertical beam gap (front_bound) is not its view.

A low box O is hit by one ring of the victim's 16-channel LiDAR on its top, so O's area
reaches back across the gap toward the victim. R, a real 0.6 m box, stands in that gap: the
victim has no return on it, neighbour J sees the face of R that lies inside O's reach. R's
area of J must stay j's report (reported_pieces): the victim's reach holds what may be
there, not what it saw (Area.seen_planes). Before, J's returns inside O's reach counted as
"in the victim's view" and only U_O cap U_JR was kept: 52 % of R's footprint.
"""

import math

import numpy as np

from proto.scan import Pose
from services.fdii import FdiiConfig, NeighbourView, run_fdii
from services.perception.geometry import oriented_rectangle
from tests.perception.scenes import box, cast, ground, sensor

from .harness_scenes import covered


def test_an_obstacle_in_the_victims_gap_reach_stays_the_neighbours_report():
    s = sensor(16, 1024)
    a, j = (0.0, 0.0, 1.8), (17.8, -12.0, 1.8)
    o = box(20.05, 0.0, 2.5, 3.0, 0.6, 0.0)      # the victim's -3.3 deg ring on its top only
    r = box(17.8, 2.25, 0.8, 4.5, 0.6, 0.0)      # in the victim's gap between rings
    z = box(17.8, 9.0, 1.0, 1.0, 1.5, 0.0)       # brings R's columns of J into the ROI
    fp_r = oriented_rectangle(np.array([17.8, 2.25]), 0.8, 4.5, 0.0)
    rng = np.random.default_rng(1)
    ra = cast([ground(), o, r, z], s, a, 0.0, rng)
    rj = cast([ground(), o, r, z], s, j, math.pi / 2, rng)
    rep = run_fdii(NeighbourView("A", ra, s, Pose(*a, 0.0)), [NeighbourView("J", rj, s, Pose(*j, math.pi / 2))],
                   FdiiConfig(), None, 0, 0)
    assert all(v.verdict == "REAL" for v in rep.verdicts)
    # O's area does reach across the gap (else this scene tests nothing)
    from services.fdii.pipeline import victim_areas
    from services.perception import PerceptionConfig, perceive

    p = perceive(ra, None, s, Pose(*a, 0.0), None, PerceptionConfig())
    assert any(ar.seen_a_l is not None for ar in victim_areas(p, "A", [], 3.0).all)
    assert covered(rep, fp_r)
