"""Certificates, the generated ACL and the per-sender rate limiter (no router needed)."""

from __future__ import annotations

import json

import json5
import pytest
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec, ed25519
from cryptography.x509.oid import NameOID

from deploy.acl import acl_config, write_acl
from deploy.certs import CertError, issue, tls_files_for
from services.ratelimit import RateLimiter


def _cert(path):
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_tls_and_signing_certificates(pki):
    ca = _cert(pki["ok"] / "ca.crt")
    tls = _cert(pki["ok"] / "A" / "tls.crt")
    sign = _cert(pki["ok"] / "A" / "sign.crt")
    tls.verify_directly_issued_by(ca)
    sign.verify_directly_issued_by(ca)
    assert isinstance(tls.public_key(), ec.EllipticCurvePublicKey)
    assert isinstance(sign.public_key(), ed25519.Ed25519PublicKey)
    assert tls.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "A"
    san = tls.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "127.0.0.1" in [str(ip) for ip in san.get_values_for_type(x509.IPAddress)]
    assert (pki["ok"] / "A" / "tls.key").stat().st_mode & 0o077 == 0
    assert (pki["ok"] / "ca.key").stat().st_mode & 0o077 == 0
    files = tls_files_for(pki["ok"], "A")
    assert files.certificate.endswith("A/tls.crt") and files.root_ca_certificate.endswith("ca.crt")


def test_certs_cli_and_errors(tmp_path):
    from services.cli import main

    assert main(["certs", "init", "--out", str(tmp_path)]) == 0
    assert main(["certs", "init", "--out", str(tmp_path)]) == 2  # no silent CA replacement
    assert main(["certs", "issue", "V1", "V2", "--out", str(tmp_path), "--ip", "10.0.0.5"]) == 0
    san = _cert(tmp_path / "V2" / "tls.crt").extensions.get_extension_for_class(x509.SubjectAlternativeName)
    assert [str(i) for i in san.value.get_values_for_type(x509.IPAddress)] == ["10.0.0.5"]
    with pytest.raises(ValueError):
        issue(tmp_path, "bad/name")
    with pytest.raises(CertError):
        tls_files_for(tmp_path, "nobody")


def test_acl_structure():
    cfg = acl_config(["A", "B"])
    assert cfg["enabled"] is True and cfg["default_permission"] == "deny"
    ids = [r["id"] for r in cfg["rules"]]
    assert len(ids) == len(set(ids))
    assert all(r["permission"] == "allow" for r in cfg["rules"])
    by_id = {r["id"]: r for r in cfg["rules"]}
    assert by_id["A:write"]["key_exprs"] == ["v2v/v1/veh/A/**", "v2v/v1/alive/A"]
    assert by_id["A:write"]["flows"] == ["ingress"]
    assert not any("sim/v1/**" in r["key_exprs"] and "put" in r["messages"]
                   and r["flows"] == ["ingress"] for r in cfg["rules"] if r["id"].startswith(("A:", "B:")))
    subjects = {s["id"]: s["cert_common_names"] for s in cfg["subjects"]}
    assert subjects["cn:A"] == ["A"] and subjects["cn:harness"] == ["harness"]
    for p in cfg["policies"]:
        assert set(p["rules"]) <= set(ids) and set(p["subjects"]) <= set(subjects)
    with pytest.raises(ValueError):
        acl_config(["A", "A"])
    with pytest.raises(ValueError):
        acl_config(["harness"])


def test_write_acl_is_json5_that_zenoh_accepts(tmp_path):
    import zenoh

    path = write_acl(["A", "B", "C"], tmp_path / "acl.json5")
    cfg = json5.loads(path.read_text())["access_control"]
    conf = zenoh.Config()
    conf.insert_json5("access_control", json.dumps(cfg))  # raises zenoh.ZError on a bad schema


def test_rate_limiter_token_bucket():
    rl = RateLimiter(rate_hz=10.0, burst=3)
    t = 1_000_000_000
    assert [rl.allow("A", t) for _ in range(5)] == [True, True, True, False, False]
    assert rl.allow("B", t)  # per sender
    assert rl.allow("A", t + 100_000_000)  # 0.1 s refills one token
    assert not rl.allow("A", t + 100_000_000)
    assert not rl.allow("A", t - 10**9)  # a clock going backwards refills nothing
    assert rl.dropped["A"] == 4 and rl.allowed["A"] == 4


def test_rate_limiter_flood_is_capped_and_state_bounded():
    rl = RateLimiter(rate_hz=20.0, burst=5, max_senders=8)
    step = 1_000_000_000 // 1000  # 1000 Hz for 1 s: 50x a 20 Hz sender
    ok = sum(rl.allow("F", i * step) for i in range(1000))
    assert 20 <= ok <= 26
    for i in range(1000):
        rl.allow(f"fake{i}", 0)
    assert len(rl._buckets) == 8 and len(rl.allowed) <= 9 and len(rl.dropped) <= 9  # + "*"
    with pytest.raises(ValueError):
        RateLimiter(rate_hz=0, burst=1)
