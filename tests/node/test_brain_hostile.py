"""The vehicle brain against hostile or broken neighbours: refused, counted, never "all clear".

Two brains on the paper's NEO scene (A is the victim). Every bad reply from B must leave
A's frame UNVERIFIED (B counted as missing) rather than letting the fake obstacle or the
real one be decided on bad evidence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from proto.envelope import decode, encode
from proto.fdii import FdiiReport
from proto.scan import Pose, ScanFrame
from services.inprocess import make_brains
from sim_harness.engine import Simulation
from sim_harness.scenario import load_scenario

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"


@pytest.fixture(scope="module")
def frame0():
    sc = load_scenario(PAPER / "neo.yaml")
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    obs = sim.observe()
    return sc, sim.sim_map, obs


def _brains(frame0, secure=None):
    sc, sim_map, obs = frame0
    brains = make_brains(sc)
    if secure is not None:
        signers, verifier = secure
        for vid, b in brains.items():
            b.set_codec({"signer": vid, "sign": signers[vid].sign}, verifier)
    for b in brains.values():
        b.on_map(encode(sim_map))
    frames = {vid: brains[vid].on_lidar(encode(obs.lidar[vid])) for vid in brains}
    return brains, frames


def _assess(brains, frames, reply: bytes | None):
    a = brains["A"]
    params = a.plan_queries(frames["A"], ["B"])
    assert params and params[0][0] == "B"
    replies = {} if reply is None else {"B": reply}
    return decode(a.on_neighbour_replies(frames["A"], replies, [] if reply else ["B"]).data, FdiiReport)


def _good_reply(brains, frames):
    params = brains["A"].plan_queries(frames["A"], ["B"])[0][1]
    return brains["B"].answer_query(params)


def test_honest_reply_detects_neo(frame0):
    brains, frames = _brains(frame0)
    assert _assess(brains, frames, _good_reply(brains, frames)).attack_class == "NEO"


def test_missing_neighbour_is_unverified_and_keeps_the_obstacle(frame0):
    brains, frames = _brains(frame0)
    rep = _assess(brains, frames, None)
    assert rep.attack_class == "UNVERIFIED" and rep.neighbours_missing == ("B",)
    assert rep.unsafe_region, "no evidence must not remove the obstacle A sees"


def _mutations(good: bytes):
    sf: ScanFrame = decode(good, ScanFrame)
    from dataclasses import replace

    yield "garbage", b"\x93\x01\x02"
    yield "truncated", good[: len(good) // 2]
    yield "wrong_sender", encode(replace(sf, vehicle_id="C"))
    yield "stale", encode(replace(sf, stamp_ns=sf.stamp_ns + 5 * 10**9))
    # a neighbour frame one LiDAR period (100 ms) from ours: a car that moved in between
    # would be "seen through" where our scan has it, so it is no evidence either
    yield "other_period", encode(replace(sf, stamp_ns=sf.stamp_ns + 100_000_000))
    yield "far_pose", encode(replace(sf, pose=Pose(sf.pose.x_m + 5000.0, sf.pose.y_m, sf.pose.z_m, 0.0),
                                     body_pose=Pose(sf.pose.x_m + 5000.0, sf.pose.y_m, 0.0, 0.0)))
    yield "bad_scan", encode(replace(sf, scan=b"not a scan"))
    yield "shape", encode(replace(sf, column_count=max(1, sf.column_count - 1)))


@pytest.mark.parametrize("case", ["garbage", "truncated", "wrong_sender", "stale", "other_period", "far_pose",
                                  "bad_scan", "shape"])
def test_bad_reply_is_refused_counted_and_unverified(frame0, case):
    brains, frames = _brains(frame0)
    bad = dict(_mutations(_good_reply(brains, frames)))[case]
    rep = _assess(brains, frames, bad)
    assert rep.attack_class == "UNVERIFIED", case
    assert "B" in rep.neighbours_missing
    assert sum(v for k, v in brains["A"].counters.items() if k.startswith("bad_reply_")) == 1


def test_signed_replies_altered_or_forged_are_refused(frame0, tmp_path):
    from deploy.certs import init_ca, issue, load_signer, load_verifier

    init_ca(tmp_path)
    for n in ("A", "B", "C"):
        issue(tmp_path, n)
    signers = {n: load_signer(tmp_path, n) for n in ("A", "B", "C")}
    secure = (signers, load_verifier(tmp_path))
    brains, frames = _brains(frame0, secure)
    good = _good_reply(brains, frames)
    assert _assess(brains, frames, good).attack_class == "NEO"
    # altered payload: flip a byte inside the signed body
    altered = bytearray(good)
    altered[len(altered) // 2] ^= 0x01
    brains, frames = _brains(frame0, secure)
    assert _assess(brains, frames, bytes(altered)).attack_class == "UNVERIFIED"
    assert brains["A"].counters["bad_reply_signature"] + brains["A"].counters["bad_reply_malformed"] == 1
    # C signs a frame claiming to be B
    sf = decode(good, ScanFrame)
    forged = encode(sf, signer="C", sign=signers["C"].sign)
    brains, frames = _brains(frame0, secure)
    assert _assess(brains, frames, forged).attack_class == "UNVERIFIED"
    assert brains["A"].counters["bad_reply_signature"] == 1
    # unsigned
    brains, frames = _brains(frame0, secure)
    assert _assess(brains, frames, encode(sf)).attack_class == "UNVERIFIED"
