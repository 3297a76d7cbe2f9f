"""Secure transport against a real router: mTLS refuses strangers, the ACL refuses forgery.

Every test checks what the legitimate receiver (the "victim", vehicle B) actually
received, with a positive control (the legitimate sender gets through on the same keys),
not just that an error was logged.
"""

from __future__ import annotations

import time

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

SETTLE_S = 0.6


@pytest.fixture(scope="module")
def victim(secure_router, pki, sec):
    """Vehicle B, subscribed to every scan, C's keys, liveliness and its own sim feed."""
    import zenoh

    got: list[tuple[str, bytes]] = []
    alive: list[str] = []
    s = zenoh.open(sec.client_config(secure_router, pki["ok"], "B"))
    try:
        subs = [s.declare_subscriber(k, lambda smp: got.append((str(smp.key_expr), smp.payload.to_bytes())))
                for k in ("v2v/v1/veh/*/scan", "v2v/v1/veh/C/**", "sim/v1/veh/B/**", "sim/v1/clock")]
        subs.append(s.liveliness().declare_subscriber("v2v/v1/alive/*", lambda smp: alive.append(
            f"{smp.kind}:{smp.key_expr}"), history=True))
        assert sec.wait_for(lambda: len(list(s.info.routers_zid())) == 1), "victim not connected"
        yield {"session": s, "got": got, "alive": alive, "subs": subs}
    finally:
        s.close()


@pytest.fixture(scope="module")
def vehicle_c(secure_router, pki, sec):
    """The real vehicle C: publishes under its own keys and answers scan queries."""
    import zenoh

    s = zenoh.open(sec.client_config(secure_router, pki["ok"], "C"))
    try:
        q = s.declare_queryable("v2v/v1/veh/C/scan", lambda query: query.reply(query.key_expr, b"C:reply"))
        assert sec.wait_for(lambda: len(list(s.info.routers_zid())) == 1)
        yield s
    finally:
        q.undeclare()
        s.close()


def _payloads(victim) -> set[bytes]:
    return {p for _, p in victim["got"]}


def _control(victim, vehicle_c, sec, marker: bytes) -> None:
    """Positive control: the real C's put on the same key reaches the victim."""
    vehicle_c.put("v2v/v1/veh/C/scan", marker)
    assert sec.wait_for(lambda: marker in _payloads(victim)), "legitimate put did not arrive"


def _forge(session, tag: bytes) -> list[bytes]:
    forged = []
    for key in ("v2v/v1/veh/C/scan", "v2v/v1/veh/C/fdii", "sim/v1/veh/B/lidar", "sim/v1/clock"):
        payload = b"FORGED:" + tag + b":" + key.encode()
        session.put(key, payload)
        forged.append(payload)
    return forged


@pytest.mark.parametrize("who", ["no_cert_tls", "no_cert_tcp", "other_ca", "other_ca_no_mtls"])
def test_strangers_are_refused_by_mtls(who, victim, vehicle_c, secure_router, pki, sec):
    import zenoh

    if who == "no_cert_tls":
        conf = sec.client_config(secure_router, pki["ok"], None, mode="peer")
    elif who == "no_cert_tcp":
        conf = sec.client_config(secure_router.replace("tls/", "tcp/"), None, None, mode="peer")
    else:  # CN "C" from another CA: same name, wrong trust anchor
        conf = sec.client_config(secure_router, pki["rogue"], "C", mtls=(who == "other_ca"), mode="peer")
    s = zenoh.open(conf)  # peer mode: opens although the router refuses it, keeps retrying
    try:
        time.sleep(SETTLE_S)
        assert list(s.info.routers_zid()) == [], f"{who} got a transport to the router"
        forged = _forge(s, who.encode())
        tok = s.liveliness().declare_token("v2v/v1/alive/C")
        time.sleep(SETTLE_S)
        tok.undeclare()
        assert list(s.info.routers_zid()) == [] and list(s.info.peers_zid()) == []
    finally:
        s.close()
    _control(victim, vehicle_c, sec, b"C:legit:" + who.encode())
    assert not set(forged) & _payloads(victim)
    assert not any(a.endswith("v2v/v1/alive/C") for a in victim["alive"])


@pytest.mark.parametrize("who", ["A", "D"])
def test_certified_party_cannot_publish_as_another(who, victim, vehicle_c, secure_router, pki, sec):
    """A (a listed vehicle) and D (valid certificate, not in the vehicle list) are
    connected, but the ACL drops every put, token and reply outside their own keys."""
    import zenoh

    s = zenoh.open(sec.client_config(secure_router, pki["ok"], who))
    try:
        assert sec.wait_for(lambda: len(list(s.info.routers_zid())) == 1), f"{who} not connected"
        fake_q = s.declare_queryable("v2v/v1/veh/C/scan", lambda q: q.reply(q.key_expr, b"FORGED:reply"))
        tok = s.liveliness().declare_token("v2v/v1/alive/C")
        time.sleep(SETTLE_S)
        forged = _forge(s, who.encode())
        replies = victim["session"].get("v2v/v1/veh/C/scan?stamp=1", timeout=1.0)
        bodies = [r.ok.payload.to_bytes() for r in replies if r.ok is not None]
        s.put(f"v2v/v1/veh/{who}/scan", b"OWN:" + who.encode())
        time.sleep(SETTLE_S)
        fake_q.undeclare()
        tok.undeclare()
    finally:
        s.close()
    _control(victim, vehicle_c, sec, b"C:legit:" + who.encode())
    assert bodies == [b"C:reply"], f"victim's query got {bodies}"
    assert not set(forged) & _payloads(victim)
    assert not any(a.endswith("v2v/v1/alive/C") for a in victim["alive"])
    # A may publish under its own keys; D (not in the ACL) may not publish at all
    assert (b"OWN:A" in _payloads(victim)) if who == "A" else (b"OWN:D" not in _payloads(victim))


def test_sim_feed_only_from_harness_and_only_to_its_vehicle(victim, secure_router, pki, sec):
    import zenoh

    spy_got: list[bytes] = []
    h = zenoh.open(sec.client_config(secure_router, pki["ok"], "harness"))
    a = zenoh.open(sec.client_config(secure_router, pki["ok"], "A"))
    try:
        spy = a.declare_subscriber("sim/v1/veh/B/**", lambda smp: spy_got.append(smp.payload.to_bytes()))
        cmds: list[bytes] = []
        hsub = h.declare_subscriber("v2v/v1/veh/*/cmd", lambda smp: cmds.append(smp.payload.to_bytes()))
        hq = h.declare_queryable("sim/v1/map", lambda q: q.reply(q.key_expr, b"MAP"))
        assert sec.wait_for(lambda: len(list(h.info.routers_zid())) == 1 and len(list(a.info.routers_zid())) == 1)
        time.sleep(SETTLE_S)
        h.put("sim/v1/veh/B/lidar", b"HARNESS:lidar:B")
        h.put("sim/v1/clock", b"HARNESS:clock")
        a.put("v2v/v1/veh/A/cmd", b"A:cmd")
        maps = [r.ok.payload.to_bytes() for r in a.get("sim/v1/map", timeout=1.0) if r.ok is not None]
        assert sec.wait_for(lambda: {b"HARNESS:lidar:B", b"HARNESS:clock"} <= _payloads(victim))
        assert sec.wait_for(lambda: b"A:cmd" in cmds)
        assert maps == [b"MAP"]
        time.sleep(0.2)
        assert spy_got == [], "vehicle A read vehicle B's sensor feed"
        spy.undeclare()
        hsub.undeclare()
        hq.undeclare()
    finally:
        a.close()
        h.close()
