"""Message authentication: signatures, who may sign what, freshness and replay.

The last test sends the signed frames through the real secure router: the replayed,
correctly signed scan and the altered one both arrive at the victim's socket and both
are refused by decode_authenticated.
"""

from __future__ import annotations

import time

import msgpack
import pytest

from proto.auth import FreshnessGuard, Signer, Verifier, decode_authenticated
from proto.envelope import encode, open_envelope
from proto.errors import WireError
from proto.scan import ScanFrame
from proto.sim import SimClock

S = 1_000_000_000
NOW = 100 * S


@pytest.fixture(scope="module")
def keys(pki):
    from deploy.certs import load_signer, load_verifier

    return {"A": load_signer(pki["ok"], "A"), "B": load_signer(pki["ok"], "B"),
            "harness": load_signer(pki["ok"], "harness"),
            "rogue_A": load_signer(pki["rogue"], "A"), "verifier": load_verifier(pki["ok"])}


def _signed(msg, signer: Signer, as_name: str | None = None) -> bytes:
    return encode(msg, signer=as_name or signer.name, sign=signer.sign)


def _cause(fn) -> str:
    with pytest.raises(WireError) as e:
        fn()
    return e.value.cause


def test_verifier_trusts_exactly_the_ca_issued_signing_certs(keys):
    assert keys["verifier"].names == {"A", "B", "C", "D", "harness", "router"}


def test_valid_signed_scan_is_accepted(keys, sec):
    frame = sec.make_scan("A", 1, NOW)
    msg = decode_authenticated(_signed(frame, keys["A"]), ScanFrame, keys["verifier"],
                               FreshnessGuard(2 * S), NOW, expect_vehicle="A")
    assert msg == frame


@pytest.mark.parametrize("case", ["unsigned", "unknown_signer", "other_ca_key", "speaks_for_other",
                                  "harness_kind_by_vehicle", "short_signature"])
def test_forged_messages_are_refused(case, keys, sec):
    v, g = keys["verifier"], FreshnessGuard(2 * S)
    frame = sec.make_scan("A", 1, NOW)
    data = {
        "unsigned": lambda: encode(frame),
        "unknown_signer": lambda: _signed(frame, keys["A"], as_name="Z"),
        "other_ca_key": lambda: _signed(frame, keys["rogue_A"]),           # right name, wrong key
        "speaks_for_other": lambda: _signed(sec.make_scan("A", 1, NOW), keys["B"]),  # B signs A's scan
        "harness_kind_by_vehicle": lambda: _signed(SimClock(1, NOW), keys["A"]),
        "short_signature": lambda: encode(frame, signer="A", sign=lambda b: keys["A"].sign(b)[:32]),
    }[case]()
    assert _cause(lambda: decode_authenticated(data, None, v, g, NOW)) == "signature"


def _alter_body(data: bytes, **changes) -> bytes:
    outer = msgpack.unpackb(data, raw=False)
    body = msgpack.unpackb(outer["b"], raw=False)
    body.update(changes)
    outer["b"] = msgpack.packb(body, use_bin_type=True)
    return msgpack.packb(outer, use_bin_type=True)


def test_altered_payload_is_refused(keys, sec):
    data = _signed(sec.make_scan("A", 1, NOW), keys["A"])
    for altered in (_alter_body(data, scan=b"\x09\x09\x09"), _alter_body(data, pose={
            "x_m": 50.0, "y_m": 2.0, "z_m": 1.8, "yaw_rad": 0.1}), _alter_body(data, seq=2)):
        assert _cause(lambda: decode_authenticated(altered, ScanFrame, keys["verifier"], None, NOW)) \
            == "signature"
    flipped = bytearray(data)
    flipped[len(flipped) // 2] ^= 0x01
    with pytest.raises(WireError):
        decode_authenticated(bytes(flipped), ScanFrame, keys["verifier"], None, NOW)


def test_replayed_signed_scan_is_refused(keys, sec):
    g, v = FreshnessGuard(2 * S), keys["verifier"]
    first = _signed(sec.make_scan("A", 5, NOW), keys["A"])
    decode_authenticated(first, ScanFrame, v, g, NOW)
    assert _cause(lambda: decode_authenticated(first, ScanFrame, v, g, NOW + 1)) == "replay"
    older = _signed(sec.make_scan("A", 4, NOW - 10), keys["A"])
    assert _cause(lambda: decode_authenticated(older, ScanFrame, v, g, NOW + 1)) == "replay"
    # the window alone refuses the same frame later on, whoever replays it
    assert _cause(lambda: decode_authenticated(first, ScanFrame, v, FreshnessGuard(2 * S),
                                               NOW + 3 * S)) == "stale"
    future = _signed(sec.make_scan("A", 6, NOW + 10 * S), keys["A"])
    assert _cause(lambda: decode_authenticated(future, ScanFrame, v, g, NOW)) == "future"
    # a query reply is an older frame by design: the window still applies, the order not
    decode_authenticated(_signed(sec.make_scan("A", 3, NOW - S), keys["A"]), ScanFrame, v, g, NOW,
                         ordered=False)


def test_restarted_sender_is_accepted_and_old_frames_stay_refused(keys, sec):
    g, v = FreshnessGuard(5 * S), keys["verifier"]
    old = _signed(sec.make_scan("A", 900, NOW), keys["A"])
    decode_authenticated(old, ScanFrame, v, g, NOW)
    decode_authenticated(_signed(sec.make_scan("A", 0, NOW + S), keys["A"]), ScanFrame, v, g, NOW + S)
    assert g.restarts["A"] == 1
    assert _cause(lambda: decode_authenticated(old, ScanFrame, v, g, NOW + S)) == "replay"


def test_reply_from_wrong_neighbour_is_a_mismatch(keys, sec):
    data = _signed(sec.make_scan("B", 1, NOW), keys["B"])
    assert _cause(lambda: decode_authenticated(data, ScanFrame, keys["verifier"], None, NOW,
                                               expect_vehicle="A")) == "mismatch"


def test_harness_signs_sim_messages(keys):
    msg = decode_authenticated(_signed(SimClock(3, NOW), keys["harness"]), SimClock, keys["verifier"],
                               FreshnessGuard(S), NOW)
    assert msg.tick == 3


def test_load_verifier_refuses_foreign_signing_cert(pki, tmp_path):
    import shutil

    from deploy.certs import CertError, load_verifier

    shutil.copytree(pki["ok"], tmp_path / "c", ignore=shutil.ignore_patterns("ca.key"))
    shutil.copy(pki["rogue"] / "A" / "sign.crt", tmp_path / "c" / "A" / "sign.crt")
    with pytest.raises(CertError, match="not issued by the CA"):
        load_verifier(tmp_path / "c")
    shutil.copy(pki["ok"] / "B" / "sign.crt", tmp_path / "c" / "A" / "sign.crt")
    with pytest.raises(CertError, match="does not match folder"):
        load_verifier(tmp_path / "c")


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_replay_and_tamper_through_the_router_are_refused(secure_router, pki, keys, sec):
    """A (the sender) puts one scan, then the same bytes again (what a relaying router or a
    recorder would replay), then a copy with its payload altered. The victim B receives all
    three bytes strings and accepts exactly the first."""
    import zenoh

    received: list[bytes] = []
    b = zenoh.open(sec.client_config(secure_router, pki["ok"], "B"))
    a = zenoh.open(sec.client_config(secure_router, pki["ok"], "A"))
    try:
        sub = b.declare_subscriber("v2v/v1/veh/A/scan", lambda smp: received.append(smp.payload.to_bytes()))
        assert sec.wait_for(lambda: all(len(list(s.info.routers_zid())) == 1 for s in (a, b)))
        time.sleep(0.5)
        data = _signed(sec.make_scan("A", 7, NOW), keys["A"])
        for payload in (data, data, _alter_body(data, scan=b"\x00\x00")):
            a.put("v2v/v1/veh/A/scan", payload)
        assert sec.wait_for(lambda: len(received) == 3), f"only {len(received)} samples arrived"
        sub.undeclare()
    finally:
        a.close()
        b.close()
    g, causes, accepted = FreshnessGuard(2 * S), [], []
    for payload in received:
        try:
            accepted.append(decode_authenticated(payload, ScanFrame, keys["verifier"], g, NOW,
                                                 expect_vehicle="A"))
        except WireError as e:
            causes.append(e.cause)
    assert [m.seq for m in accepted] == [7] and causes == ["replay", "signature"]
    assert accepted[0] == sec.make_scan("A", 7, NOW)
    assert open_envelope(received[0]).signer == "A"
