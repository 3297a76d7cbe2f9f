"""Fixtures for the security tests: a development PKI, a rogue CA, and a secure router.

The router is a real subprocess (``v2v router --secure``) on ``tls/127.0.0.1:<free port>``;
it is ended by its PID only.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

VEHICLES = ["A", "B", "C"]
V2V = str(Path(sys.executable).with_name("v2v"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def pki(tmp_path_factory) -> dict[str, Path]:
    """``{"ok": certs of the real CA, "rogue": certs of another CA}``; ``D`` has a valid
    certificate of the real CA but is not in the vehicle list (so not in the ACL)."""
    from deploy.certs import init_ca, issue

    root = tmp_path_factory.mktemp("pki")
    ok, rogue = root / "ok", root / "rogue"
    init_ca(ok)
    for name in [*VEHICLES, "D", "harness", "router"]:
        issue(ok, name)
    init_ca(rogue)
    for name in ["A", "C", "harness"]:
        issue(rogue, name)
    return {"ok": ok, "rogue": rogue}


@pytest.fixture(scope="module")
def secure_router(pki, tmp_path_factory):
    """A running ``v2v router --secure`` with the generated ACL; yields its endpoint."""
    from deploy.acl import write_acl

    acl = write_acl(VEHICLES, tmp_path_factory.mktemp("acl") / "acl.json5")
    ep = f"tls/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([V2V, "router", "--secure", "--certs", str(pki["ok"]), "--acl", str(acl),
                             "--listen", ep], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()  # "v2v router: listening on ..." once the session is open
        if "listening" not in line:
            proc.kill()
            pytest.fail(f"router did not start: {line}{proc.communicate(timeout=10)[0]}")
        yield ep
    finally:
        from services.procs import stop_process

        stop_process(proc)


def client_config(ep: str, certs: Path | None, name: str | None, mtls: bool = True,
                  mode: str = "client"):
    """A client config: ``certs``/``name`` give its mTLS pair; ``name=None`` connects with
    TLS (server authenticated) but without a client certificate. ``mode="peer"`` opens
    even when no router accepts it (a rogue that keeps trying while it publishes)."""
    import json

    from deploy.certs import tls_files_for
    from services.zconfig import ZenohSettings, build_config

    if name is not None:
        conf = build_config(ZenohSettings(mode=mode, connect=(ep,), tls=tls_files_for(certs, name)))
        if not mtls:
            conf.insert_json5("transport/link/tls/enable_mtls", "false")
        return conf
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([ep]))
    conf.insert_json5("connect/timeout_ms", "1500")
    conf.insert_json5("connect/exit_on_failure", "false")
    if ep.startswith("tls/"):
        conf.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(certs / "ca.crt")))
    return conf


def make_scan(vid: str, seq: int, stamp_ns: int, payload: bytes = b"\x01\x02\x03"):
    from proto.scan import BodySize, Pose, ScanFrame, SensorModel

    sensor = SensorModel(np.linspace(-0.3, 0.2, 4), -np.pi, 2 * np.pi / 16, 16, 100.0, 0.02)
    return ScanFrame(vid, seq, stamp_ns, Pose(1.0, 2.0, 1.8, 0.1), Pose(1.0, 2.0, 0.0, 0.1),
                     BodySize(), sensor, payload, 0, 16)


def wait_for(pred, timeout_s: float = 3.0, step_s: float = 0.02) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return bool(pred())


@pytest.fixture(scope="session")
def sec():
    """The helpers above, as a fixture (test modules do not import conftest)."""
    import types

    return types.SimpleNamespace(client_config=client_config, make_scan=make_scan,
                                 wait_for=wait_for, free_port=free_port)
