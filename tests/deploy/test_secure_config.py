"""The secure routers' zenohd config, opened by the same Zenoh config crate zenohd uses.

``deploy.secure_setup.prepare`` writes ``router-secure.json5`` (TLS + the generated ACL) for
docker compose's zenohd; here its container paths are mapped to the test's certificate
folder and it is opened as a router on loopback: a vehicle with its certificate may
publish under its own keys, not under another vehicle's, and a client without a
certificate is not let in.
"""

from __future__ import annotations

import json
import queue
import socket
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from deploy.certs import tls_files_for  # noqa: E402
from deploy.secure_setup import prepare  # noqa: E402
from services.zconfig import ZenohSettings, build_config  # noqa: E402

pytestmark = pytest.mark.integration


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_generated_zenohd_config_serves_mtls_with_the_acl(tmp_path: Path) -> None:
    cfg_path = prepare(tmp_path, ["A", "B"])
    port = _free_port()
    text = cfg_path.read_text().replace('"/certs/', f'"{tmp_path}/')
    conf = zenoh.Config.from_json5(text)
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    conf.insert_json5("plugins", "{}")
    ep = f"tls/127.0.0.1:{port}"
    got: queue.Queue = queue.Queue()
    router = zenoh.open(conf)
    try:
        a = zenoh.open(build_config(ZenohSettings(connect=(ep,), tls=tls_files_for(tmp_path, "A"))))
        b = zenoh.open(build_config(ZenohSettings(connect=(ep,), tls=tls_files_for(tmp_path, "B"))))
        try:
            b.declare_subscriber("v2v/v1/veh/*/scan", lambda s: got.put(str(s.key_expr)))
            time.sleep(0.5)
            own = a.declare_publisher("v2v/v1/veh/A/scan")
            forged = a.declare_publisher("v2v/v1/veh/B/scan")
            t_end = time.monotonic() + 3.0
            keys: set[str] = set()
            while time.monotonic() < t_end and "v2v/v1/veh/A/scan" not in keys:
                own.put(b"x")
                forged.put(b"y")
                try:
                    keys.add(got.get(timeout=0.2))
                except queue.Empty:
                    pass
            time.sleep(0.3)
            while not got.empty():
                keys.add(got.get())
            assert keys == {"v2v/v1/veh/A/scan"}
        finally:
            a.close()
            b.close()
        plain = zenoh.Config()
        for k, v in (("mode", '"client"'), ("scouting/multicast/enabled", "false"),
                     ("connect/endpoints", json.dumps([ep])), ("connect/timeout_ms", "1000"),
                     ("connect/exit_on_failure", "true"),
                     ("transport/link/tls/root_ca_certificate", json.dumps(str(tmp_path / "ca.crt")))):
            plain.insert_json5(k, v)
        with pytest.raises(zenoh.ZError):  # CA known but no client certificate: refused
            zenoh.open(plain).close()
    finally:
        router.close()
