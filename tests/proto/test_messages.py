"""Round trip of every valid message (hypothesis strategies), signed and unsigned.

Equality is checked on the msgpack encoding of ``to_body()`` (bit-exact, NaN included), so
classes with ``eq=False`` (numpy fields) compare the same way as the others.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import proto.control  # noqa: F401  - register every kind (see services/fuzz.py)
import proto.fdii  # noqa: F401
import proto.occupied  # noqa: F401
import proto.sim  # noqa: F401
from proto.control import ControlCommand
from proto.envelope import decode, encode, open_envelope, registered_kinds
from proto.fdii import ATTACK_CLASSES, SUBJECTS, VERDICTS, FdiiReport, UnsafePolygon, Verdict
from proto.occupied import AREA_TAGS, OccupiedArea, OccupiedAreas
from proto.scan import BodySize, Pose, ScanFrame, SensorModel
from proto.sim import CONTROL_MODELS, SimClock, SimLidar, SimMap, SimState, Wall
from proto.wire import packb

SET = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

ids = st.from_regex(r"[A-Za-z0-9_-]{1,32}", fullmatch=True)
u63 = st.integers(0, 2**63 - 1)
coord = st.floats(-1e5, 1e5, allow_nan=False)
poses = st.builds(Pose, coord, coord, st.floats(-100, 100), st.floats(-3.2, 3.2))
bodies = st.builds(BodySize, st.floats(0.1, 30), st.floats(0.1, 30), st.floats(0.1, 30))


@st.composite
def sensors(draw):
    ch = draw(st.integers(1, 8))
    cols = draw(st.integers(1, 64))
    el = draw(hnp.arrays(np.float64, ch, elements=st.floats(-1.5, 1.5)))
    return SensorModel(el, draw(st.floats(-6, 6)), draw(st.floats(1e-4, 6.28)), cols,
                       draw(st.floats(1, 1000)), draw(st.floats(0, 100)), draw(st.floats(0, 100)),
                       draw(st.floats(0, 100)))


@st.composite
def scan_frames(draw):
    s = draw(sensors())
    start = draw(st.integers(0, s.columns - 1))
    return ScanFrame(draw(ids), draw(u63), draw(u63), draw(poses), draw(poses), draw(bodies), s,
                     draw(st.binary(max_size=256)), start, draw(st.integers(1, s.columns)))


def polys(max_n: int = 12):
    return hnp.arrays(np.float64, st.tuples(st.integers(1, max_n), st.just(2)), elements=coord)


occupied_areas = st.builds(OccupiedArea, polys(), ids, st.sampled_from(AREA_TAGS), st.floats(0, 100))
float_maps = st.dictionaries(st.text(max_size=20), st.floats(allow_infinity=False), max_size=5)
verdicts = st.builds(Verdict, st.sampled_from(SUBJECTS), st.integers(0, 1 << 20), st.sampled_from(VERDICTS),
                     st.sampled_from(ATTACK_CLASSES), polys(), st.lists(ids, max_size=4).map(tuple), float_maps)


@st.composite
def unsafe_polygons(draw):
    n = draw(st.integers(0, 8))
    fin = st.floats(-1e6, 1e6)
    return UnsafePolygon(draw(hnp.arrays(np.float64, (n, 2), elements=coord)),
                         draw(hnp.arrays(np.float64, (n, 2), elements=fin)),
                         draw(hnp.arrays(np.float64, n, elements=fin)), draw(st.sampled_from(UnsafePolygon.SOURCES)))


@st.composite
def sim_lidars(draw):
    s = draw(sensors())
    ranges = draw(hnp.arrays(np.float32, (s.channels, s.columns),
                             elements=st.one_of(st.just(float("nan")),
                                                st.floats(0, float(np.float32(s.max_range_m * 0.999)), width=32))))
    extra = draw(hnp.arrays(np.float32, st.tuples(st.integers(0, 10), st.just(3)),
                            elements=st.floats(-2000, 2000, width=32)))
    twist = draw(st.tuples(st.floats(-200, 200), st.floats(-200, 200), st.floats(-1000, 1000)))
    delta = draw(st.none() | st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-3.14, 3.14)))
    return SimLidar(draw(ids), draw(u63), draw(u63), draw(poses), draw(poses), draw(bodies), s, ranges, extra,
                    draw(st.integers(0, 10_000_000_000)), twist, delta, draw(st.none() | poses))


walls = st.tuples(st.tuples(coord, coord), st.tuples(coord, coord)).filter(
    lambda se: math.dist(*se) > 0).flatmap(lambda se: st.builds(Wall, st.just(se[0]), st.just(se[1]),
                                                                st.floats(0.01, 1000), st.floats(0.01, 1000)))
small_vec = lambda n, lo, hi: hnp.arrays(np.float64, n, elements=st.floats(lo, hi))  # noqa: E731

STRATEGIES = {
    "ScanFrame": scan_frames(),
    "OccupiedAreas": st.builds(OccupiedAreas, ids, u63, u63, poses, st.lists(occupied_areas, max_size=4).map(tuple)),
    "FdiiReport": st.builds(FdiiReport, ids, u63, u63, st.sampled_from(ATTACK_CLASSES),
                            st.lists(verdicts, max_size=3).map(tuple), st.lists(unsafe_polygons(), max_size=3).map(tuple),
                            st.lists(ids, max_size=4).map(tuple), st.lists(ids, max_size=4).map(tuple),
                            st.booleans(), float_maps),
    "ControlCommand": st.builds(ControlCommand, ids, u63, u63, st.sampled_from(CONTROL_MODELS),
                                st.integers(0, 8).flatmap(lambda n: small_vec(n, -1e3, 1e3)), st.booleans(),
                                st.text(max_size=50), st.floats(0, 1e7), st.integers(-1, 2**63 - 1),
                                st.integers(-1, 2**63 - 1)),
    "SimMap": st.builds(SimMap, st.lists(walls, max_size=4).map(tuple), st.text(max_size=30)),
    "SimLidar": sim_lidars(),
    "SimState": st.builds(SimState, ids, u63, u63, st.sampled_from(CONTROL_MODELS),
                          st.integers(0, 16).flatmap(lambda n: small_vec(n, -1e5, 1e5)),
                          hnp.arrays(np.float64, 2, elements=st.one_of(st.just(float("nan")), coord)),
                          st.integers(-1, 2**63 - 1)),
    "SimClock": st.builds(SimClock, u63, u63, st.booleans()),
}


def test_every_registered_kind_has_a_strategy():
    assert set(STRATEGIES) >= {"ScanFrame", "OccupiedAreas", "FdiiReport", "ControlCommand", "SimMap",
                               "SimLidar", "SimState", "SimClock"}
    missing = set(registered_kinds()) - set(STRATEGIES)
    if missing:
        pytest.skip(f"kinds without a round-trip strategy yet (add them here): {sorted(missing)}")


@pytest.mark.parametrize("kind", sorted(STRATEGIES))
def test_round_trip(kind):
    @SET
    @given(STRATEGIES[kind])
    def check(msg):
        data = encode(msg)
        out = decode(data, expect=type(msg))
        assert type(out) is type(msg)
        assert packb(out.to_body()) == packb(msg.to_body())
        assert encode(out) == data  # deterministic: decode(encode(m)) re-encodes to the same bytes

    check()


def test_signed_round_trip_keeps_signer_and_signature():
    from cryptography.hazmat.primitives.asymmetric import ed25519

    from proto.auth import Signer

    signer = Signer("A", ed25519.Ed25519PrivateKey.generate())
    msg = SimClock(1, 2, True)
    env = open_envelope(encode(msg, signer="A", sign=signer.sign))
    assert env.signer == "A" and len(env.signature) == 64
    signer.public_key().verify(env.signature, env.body)



@pytest.mark.parametrize("body, cause", [({"odom_dx_m": 0.1}, "params"),
                                         ({"odom_dx_m": 0.1, "odom_dy_m": 0.0, "odom_dyaw_rad": float("nan")},
                                          "non_finite"),
                                         ({"odom_dx_m": 1e9, "odom_dy_m": 0.0, "odom_dyaw_rad": 0.0}, "range")])
def test_a_bad_odometry_delta_is_refused_with_its_cause(body, cause):
    """SimLidar's optional odometry delta: all three keys or none, finite, within bounds."""
    from proto.errors import WireError
    from proto.wire import Reader

    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06)
    msg = SimLidar("A", 1, 10**9, Pose(1.0, 2.0, 1.8, 0.3), Pose(1.0, 2.0, 0.0, 0.3), BodySize(4.5, 1.8, 1.5),
                   sensor, np.full((4, 8), np.nan, np.float32), pose_lag_ns=10**8)
    assert SimLidar.from_body(Reader(msg.to_body(), "SimLidar")).odom_delta is None   # absent: None
    with pytest.raises(WireError) as e:
        SimLidar.from_body(Reader({**msg.to_body(), **body}, "SimLidar"))
    assert e.value.cause == cause


@pytest.mark.parametrize("delta", [(0.0, 0.0, 4.0), (2500.0, 0.0, 0.0), (0.0, float("inf"), 0.0), (0.0, 0.0)])
def test_the_constructor_refuses_what_the_decoder_refuses(delta):
    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06)
    with pytest.raises(ValueError, match="odom_delta"):
        SimLidar("A", 1, 10**9, Pose(1.0, 2.0, 1.8, 0.3), Pose(1.0, 2.0, 0.0, 0.3), BodySize(4.5, 1.8, 1.5),
                 sensor, np.full((4, 8), np.nan, np.float32), pose_lag_ns=10**8, odom_delta=delta)


def test_the_ego_pose_is_optional_and_decoded_strictly():
    """SimLidar's optional ego pose (the vehicle's own state's pose): absent is None, present
    round-trips, and a bad one is refused with its cause, never read as "no ego pose"."""
    from proto.errors import WireError
    from proto.wire import Reader

    sensor = SensorModel(np.radians(np.linspace(10, -30, 4)), -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06)
    msg = SimLidar("A", 1, 10**9, Pose(1.0, 2.0, 1.8, 0.3), Pose(1.0, 2.0, 0.0, 0.3), BodySize(4.5, 1.8, 1.5),
                   sensor, np.full((4, 8), np.nan, np.float32))
    assert SimLidar.from_body(Reader(msg.to_body(), "SimLidar")).ego_pose is None
    ego = Pose(1.2, 1.9, 1.8, 0.31)
    with_ego = dataclasses.replace(msg, ego_pose=ego)
    assert SimLidar.from_body(Reader(with_ego.to_body(), "SimLidar")).ego_pose == ego
    for bad, cause in (({"x_m": float("nan"), "y_m": 0.0, "z_m": 1.8, "yaw_rad": 0.0}, "non_finite"),
                       ({"x_m": 1e12, "y_m": 0.0, "z_m": 1.8, "yaw_rad": 0.0}, "range"),
                       ({"x_m": 1.0, "y_m": 0.0, "z_m": 1.8}, "type"), (7, "type")):
        with pytest.raises(WireError) as e:
            SimLidar.from_body(Reader({**msg.to_body(), "ego_pose": bad}, "SimLidar"))
        assert e.value.cause == cause, (bad, e.value.cause)
    with pytest.raises(ValueError, match="ego_pose"):
        dataclasses.replace(msg, ego_pose=(1.0, 2.0, 0.3))
