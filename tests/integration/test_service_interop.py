"""A running deployment seen from outside: queries, refusals, status, a third-party client."""

from __future__ import annotations

import base64
import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from proto import keys
from proto.envelope import decode, open_envelope
from proto.scan import ScanFrame
from proto.scan_codec import decode_scan
from services.procs import ProcessGroup, v2v_argv
from services.zconfig import ZenohSettings, build_config

from .conftest import long_scene, wait_until

pytestmark = pytest.mark.integration

ZENOH_CLI = str(Path(sys.executable).parent / "zenoh")


@pytest.fixture
def deployment(router, tmp_path):
    """Router + harness (realtime, 8 s of PRA2) + vehicles A and B."""
    endpoint, group = router
    for vid in ("A", "B"):
        group.start(f"vehicle-{vid}", v2v_argv("vehicle", "--id", vid, "--connect", endpoint))
    group.start("harness", v2v_argv("harness", str(long_scene(tmp_path)), "--connect", endpoint,
                                    "--mode", "realtime", "--record", str(tmp_path / "rec.jsonl")))
    with zenoh.open(build_config(ZenohSettings(connect=(endpoint,)))) as session:
        seen: list = []
        sub = session.declare_subscriber(keys.vehicle_key("B", "scan"), lambda s: seen.append(s.payload.to_bytes()))
        assert wait_until(lambda: len(seen) >= 2, 40), "no scan from B"
        sub.undeclare()
        yield endpoint, session, decode(seen[-1], ScanFrame)


def _get(session, selector: str):
    return list(session.get(selector, timeout=2.0))


def test_scan_query_crops_and_refuses(deployment):
    endpoint, session, latest = deployment
    key = keys.vehicle_key("B", "scan")
    q = keys.ScanQuery(latest.stamp_ns, (-44.0, 136.0, -40.0, 138.0)).to_parameters()
    replies = _get(session, f"{key}?{q}")
    assert len(replies) == 1 and replies[0].ok is not None
    cropped = decode(replies[0].ok.payload.to_bytes(), ScanFrame)
    assert cropped.vehicle_id == "B" and abs(cropped.stamp_ns - latest.stamp_ns) <= 150_000_000
    assert 0 < cropped.column_count < cropped.sensor.columns // 4
    assert decode_scan(cropped.scan).ranges_m.shape == (cropped.sensor.channels, cropped.column_count)
    full = decode(_get(session, f"{key}?stamp={latest.stamp_ns}")[0].ok.payload.to_bytes(), ScanFrame)
    assert full.column_count == full.sensor.columns and len(cropped.scan) < len(full.scan) / 4
    for bad in ("stamp=abc", "roi=1,2,3,4", f"stamp={latest.stamp_ns};roi=1,2", f"stamp={latest.stamp_ns + 30_000_000_000}"):
        r = _get(session, f"{key}?{bad}")
        assert len(r) == 1 and r[0].err is not None, bad
    status = json.loads(_get(session, keys.vehicle_key("B", "status"))[0].ok.payload.to_bytes())
    counters = status["counters"]
    assert counters.get("query_refused_params", 0) >= 3 and counters.get("query_refused_no_frame", 0) >= 1


def test_third_party_zenoh_cli_sees_the_service(deployment):
    """zenoh-cli (PyPI) subscribes to v2v/v1/** and gets a scan; everything decodes."""
    endpoint, session, latest = deployment
    base = [ZENOH_CLI, "--mode", "client", "--connect", endpoint, "--cfg", "scouting/multicast/enabled:false"]
    sel = f"{keys.vehicle_key('B', 'scan')}?stamp={latest.stamp_ns};roi=-44,136,-40,138"
    got = subprocess.run(base + ["get", "-s", sel, "--decoder", "base64"], capture_output=True, text=True,
                         timeout=20).stdout.strip().splitlines()
    frames = [decode(base64.b64decode(x.strip()), ScanFrame) for x in got if x.strip()]
    assert frames and frames[0].vehicle_id == "B"
    try:
        out = subprocess.run(base + ["subscribe", "-k", "v2v/v1/**", "--decoder", "base64"],
                             capture_output=True, text=True, timeout=4).stdout
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
    kinds = set()
    for line in out.splitlines():
        line = line.strip()
        if line:
            kinds.add(open_envelope(base64.b64decode(line)).kind)
    assert {"ScanFrame", "OccupiedAreas", "FdiiReport", "ControlCommand"} <= kinds, kinds
