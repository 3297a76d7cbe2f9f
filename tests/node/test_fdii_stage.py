"""FdiiStage reuses its own frame's areas only when run_fdii would build the same ones."""

from __future__ import annotations

import dataclasses

import numpy as np

import services.fdii.pipeline as pipeline
from proto.scan import Pose
from services.fdii import NeighbourView, run_fdii
from services.node.fdii_adapter import FdiiStage


def _view(m) -> NeighbourView:  # noqa: ANN001
    return NeighbourView(m.vehicle_id, m.ranges_m, m.sensor, m.pose, m.body_pose, m.body, m.extra_points_m)


def _summary(rep):  # noqa: ANN001
    return (rep.attack_class, [(v.subject, v.index, v.verdict, v.attack_class) for v in rep.verdicts],
            [(u.source, np.asarray(u.vertices_m).tobytes()) for u in rep.unsafe_region])


def test_areas_reused_only_for_the_same_bodies(monkeypatch, street) -> None:
    smap, frames = street
    calls = []
    orig = pipeline.victim_areas
    monkeypatch.setattr(pipeline, "victim_areas", lambda *a, **k: calls.append(1) or orig(*a, **k))
    stage = FdiiStage()
    for lidar in frames:  # the second frame is perceived with B's body from the first reply
        p, _ = stage.perceive_own(lidar["A"], smap)
        calls.clear()
        got = stage.assess(lidar["A"], p, [_view(lidar["B"])], [], smap)
    assert calls == [], "B did not move: run_fdii must reuse the areas perceive_own built"
    fresh = run_fdii(_view(frames[-1]["A"]), [_view(frames[-1]["B"])], stage.config, smap, got.seq, got.stamp_ns)
    assert _summary(got) == _summary(fresh)
    # B now reports itself elsewhere: 0.5 mm (the same points explained: the perception and
    # the point areas are kept, B's body and shadow built again) or 1 m (perceived again);
    # either way the report is run_fdii's from scratch
    lidar = frames[-1]
    b = lidar["B"]
    for dx, counter in ((5e-4, "perception_reused"), (1.0, "perceived_again")):
        moved = dataclasses.replace(b, body_pose=Pose(b.body_pose.x_m + dx, b.body_pose.y_m, 0.0, b.body_pose.yaw_rad))
        p, _ = stage.perceive_own(lidar["A"], smap)
        before = stage.counters[counter]
        calls.clear()
        got = stage.assess(lidar["A"], p, [_view(moved)], [], smap)
        assert stage.counters[counter] == before + 1
        assert calls == ([] if counter == "perception_reused" else [1])
        fresh = run_fdii(_view(lidar["A"]), [_view(moved)], stage.config, smap, got.seq, got.stamp_ns)
        assert _summary(got) == _summary(fresh)
