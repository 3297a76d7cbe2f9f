"""The early query: asked before perceiving, used only when it covers the frame's ROI."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from proto.envelope import decode, encode
from proto.keys import parse_scan_query
from proto.scan import ScanFrame
from services.node.brain import VehicleBrain, VehicleConfig
from services.node.fdii_adapter import neighbour_view
from services.node.frames import column_window, mm_box, window_view


@pytest.fixture(scope="module")
def world(street):
    return street


def _brains(smap, **kw):
    out = {}
    for vid in "AB":
        b = VehicleBrain(VehicleConfig(vid, **kw))
        b.on_map(encode(smap))
        out[vid] = b
    return out


def test_prefetch_asks_for_the_last_roi_grown(world) -> None:
    smap, frames = world
    br = _brains(smap)
    a = br["A"]
    first = a.receive_lidar(encode(frames[0]["A"]))
    assert a.plan_prefetch(first, ["B"]) == []          # nothing known yet: ask after perceiving
    f0 = a.perceive_frame(first)
    assert f0.roi_m is not None
    nxt = a.receive_lidar(encode(frames[1]["A"]))
    plans = a.plan_prefetch(nxt, ["A", "B"])
    assert [nb for nb, _ in plans] == ["B"]
    q = parse_scan_query(plans[0][1])
    m = a.config.prefetch_margin_m
    assert q.stamp_ns == nxt.stamp_ns
    assert np.allclose(q.roi_m, (f0.roi_m[0] - m, f0.roi_m[1] - m, f0.roi_m[2] + m, f0.roi_m[3] + m), atol=1e-3)  # mm on the wire
    off = _brains(smap, prefetch=False)["A"]
    off.perceive_frame(off.receive_lidar(encode(frames[0]["A"])))
    assert off.plan_prefetch(off.receive_lidar(encode(frames[1]["A"])), ["B"]) == []


def _answer(b: VehicleBrain, stamp_ns: int, roi) -> bytes:
    from proto.keys import ScanQuery

    return b.answer_query(ScanQuery(stamp_ns, roi).to_parameters())


def _columns(sf: ScanFrame) -> set[int]:
    n = sf.sensor.columns
    return {(sf.column_start + i) % n for i in range(sf.column_count)}


def test_covers_refuses_another_frame(world) -> None:
    smap, frames = world
    br = _brains(smap)
    br["B"].receive_lidar(encode(frames[0]["B"]))
    fa0 = br["A"].on_lidar(encode(frames[0]["A"]))
    old = _answer(br["B"], fa0.lidar.stamp_ns, None)          # B's frame 0, full scan
    fa1 = br["A"].on_lidar(encode(frames[1]["A"]))
    assert br["A"].covers(old, fa0, "B")
    assert not br["A"].covers(old, fa1, "B")                  # B had no frame 1 yet: ask again


def test_covers_refuses_junk_and_accepts_everything_without_roi(world) -> None:
    smap, frames = world
    br = _brains(smap)
    fa = br["A"].on_lidar(encode(frames[0]["A"]))
    br["B"].receive_lidar(encode(frames[0]["B"]))
    assert not br["A"].covers(b"\x00junk", fa, "B")
    data = _answer(br["B"], fa.lidar.stamp_ns, (-47.0, 136.0, -46.0, 137.0))
    assert br["A"].covers(data, dataclasses.replace(fa, roi_m=None), "B")
    assert not br["A"].covers(data, fa, "A")             # not from the vehicle it claims
    small = (-47.0, 136.0, -46.0, 137.0)
    assert br["A"].covers(data, dataclasses.replace(fa, roi_m=small), "B")
    grown = _answer(br["B"], fa.lidar.stamp_ns, (-49.0, 134.0, -44.0, 139.0))
    assert br["A"].covers(grown, dataclasses.replace(fa, roi_m=small), "B")
    assert not br["A"].covers(data, dataclasses.replace(fa, roi_m=(-49.0, 134.0, -44.0, 139.0)), "B")


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-80, 30), st.floats(125, 150), st.floats(0.5, 30), st.floats(0.5, 15)),
       st.tuples(st.floats(-80, 30), st.floats(125, 150), st.floats(0.5, 30), st.floats(0.5, 15)))
@example(r1=(-55.0, 126.0, 1.0, 15.0), r2=(-56.0, 126.0, 1.0, 15.0))
def test_covers_means_every_column_of_the_roi_is_there(world, r1, r2) -> None:
    smap, frames = world
    br = _brains(smap)
    fa = br["A"].on_lidar(encode(frames[0]["A"]))
    br["B"].receive_lidar(encode(frames[0]["B"]))
    roi1 = mm_box((r1[0], r1[1], r1[0] + r1[2], r1[1] + r1[3]))   # frame ROIs are whole mm (as on the wire)
    roi2 = mm_box((r2[0], r2[1], r2[0] + r2[2], r2[1] + r2[3]))
    early = _answer(br["B"], fa.lidar.stamp_ns, roi1)
    direct = decode(_answer(br["B"], fa.lidar.stamp_ns, roi2), ScanFrame)
    got = decode(early, ScanFrame)
    ok = br["A"].covers(early, dataclasses.replace(fa, roi_m=roi2), "B")
    assert ok == (_columns(direct) <= _columns(got))
    if roi1 == roi2:
        assert ok
    assert column_window(got, roi2) == (direct.column_start, direct.column_count)
    if ok:  # the early answer cut to this ROI is the answer for it
        cut = window_view(neighbour_view(got), got, roi2)
        want = neighbour_view(direct)
        assert cut.column_start == want.column_start
        assert np.array_equal(cut.ranges_m, want.ranges_m, equal_nan=True)
        assert np.array_equal(cut.extra_points_m, want.extra_points_m)


def test_max_neighbours_asks_the_nearest(world) -> None:
    smap, frames = world
    a = VehicleBrain(VehicleConfig("A", max_neighbours=1))
    a.on_map(encode(smap))
    f = a.on_lidar(encode(frames[0]["A"]))
    a.neighbour_poses.update({"B": (0, f.lidar.pose.x_m + 30.0, f.lidar.pose.y_m),
                              "C": (0, f.lidar.pose.x_m + 5.0, f.lidar.pose.y_m)})
    assert [nb for nb, _ in a.plan_queries(f, ["B", "C", "D"])] == ["C"]   # D: position unknown, last
    every = VehicleBrain(VehicleConfig("A"))
    every.on_map(encode(smap))
    g = every.on_lidar(encode(frames[0]["A"]))
    assert [nb for nb, _ in every.plan_queries(g, ["B", "C", "D"])] == ["B", "C", "D"]
    with pytest.raises(ValueError):
        VehicleConfig("A", max_neighbours=-1)
