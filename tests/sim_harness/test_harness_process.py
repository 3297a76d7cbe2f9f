"""Integration: a Zenoh router and ``v2v harness`` in subprocesses, a tiny fake vehicle here."""

from __future__ import annotations

import os
import queue
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from services.procs import stop_process
import yaml

from harness_testutil import small_scene

zenoh = pytest.importorskip("zenoh")

from proto import keys  # noqa: E402
from proto.control import ControlCommand  # noqa: E402
from proto.envelope import decode, encode  # noqa: E402
from proto.fdii import FdiiReport  # noqa: E402
from proto.sim import SimLidar, SimMap, SimState  # noqa: E402
from sim_harness.record import read_record, spoofed_mask  # noqa: E402

pytestmark = pytest.mark.integration
BIN = Path(sys.executable).parent

ROUTER = """
import sys, time, zenoh
c = zenoh.Config()
c.insert_json5("mode", '"router"')
c.insert_json5("listen/endpoints", '["tcp/127.0.0.1:%d"]')
c.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(c)
print("up", flush=True)
try:
    sys.stdin.read()
finally:
    s.close()
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop(p: subprocess.Popen) -> None:
    stop_process(p)


def test_harness_plays_a_scene_with_a_fake_vehicle(tmp_path):
    port = free_port()
    d = small_scene(duration_s=0.3, attack={"kind": "PRA", "victim": "A", "center": [8.0, 0.0], "radius": 1.3})
    d["vehicles"][0].update(controller="mpc", dynamics="double_integrator", goal=[30.0, 0.0])
    scen = tmp_path / "scene.yaml"
    scen.write_text(yaml.safe_dump(d))
    rec_path = tmp_path / "run.jsonl"
    router = subprocess.Popen([sys.executable, "-c", ROUTER % port], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    harness = None
    session = None
    try:
        assert router.stdout.readline().strip() == "up"
        endpoint = f"tcp/127.0.0.1:{port}"
        harness = subprocess.Popen([str(BIN / "v2v"), "harness", str(scen), "--connect", endpoint,
                                    "--record", str(rec_path), "--alive-timeout-s", "20", "--deadline-ms", "3000"],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                   env={**os.environ, "PYTHONUNBUFFERED": "1"})
        c = zenoh.Config()
        c.insert_json5("mode", '"client"')
        c.insert_json5("connect/endpoints", f'["{endpoint}"]')
        c.insert_json5("scouting/multicast/enabled", "false")
        session = zenoh.open(c)
        inbox: queue.SimpleQueue = queue.SimpleQueue()
        subs = [session.declare_subscriber("sim/v1/veh/*/state", lambda s: inbox.put(("state", s.payload.to_bytes()))),
                session.declare_subscriber("sim/v1/veh/*/lidar", lambda s: inbox.put(("lidar", s.payload.to_bytes())))]
        pubs = {(v, t): session.declare_publisher(keys.vehicle_key(v, t)) for v in ("A", "B") for t in ("cmd", "fdii")}
        tokens = [session.liveliness().declare_token(keys.alive_key(v)) for v in ("A", "B")]
        the_map = None
        for _ in range(100):
            replies = [r.ok for r in session.get(keys.SIM_MAP_KEY, timeout=1.0) if r.ok is not None]
            if replies:
                the_map = decode(replies[0].payload.to_bytes(), expect=SimMap)
                break
            time.sleep(0.1)
        assert the_map is not None and the_map.name == "t"
        n_lidar = 0
        deadline = time.monotonic() + 60
        while harness.poll() is None and time.monotonic() < deadline:
            try:
                kind, data = inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            if kind == "state":
                st = decode(data, expect=SimState)
                assert st.lockstep
                u = np.array([0.2, 0.0]) if st.model == "double_integrator" else np.zeros(0)
                pubs[(st.vehicle_id, "cmd")].put(encode(ControlCommand(st.vehicle_id, st.tick, st.stamp_ns,
                                                                       st.model, u, lidar_seq=st.lidar_seq)))
            else:
                fr = decode(data, expect=SimLidar)
                n_lidar += 1
                cls = "PRA2" if len(fr.extra_points_m) else "NONE"
                pubs[(fr.vehicle_id, "fdii")].put(encode(FdiiReport(fr.vehicle_id, fr.seq, fr.stamp_ns, cls)))
        out = harness.communicate(timeout=30)[0]
        assert harness.returncode == 0, out
        for t in tokens:
            t.undeclare()
        for s in subs:
            s.undeclare()
    finally:
        if session is not None:
            session.close()
        if harness is not None:
            stop(harness)
        router.stdin.close()
        stop(router)
    rec = read_record(rec_path)
    assert rec.header["name"] == "t" and rec.header["mode"] == "lockstep"
    assert len(rec.ticks) == 10 and [t["tick"] for t in rec.ticks] == list(range(10))
    assert rec.summary["misses"] == {"A": 0, "B": 0} and rec.summary["failures"] == []
    assert all(t["commands"]["A"]["tick"] == t["tick"] for t in rec.ticks)
    frames = rec.frames()
    assert len(frames) == 3 and n_lidar == 6
    va = frames[0]["truth"]["vehicles"]["A"]
    assert va["label"] in ("PRA1", "PRA2", "PRA3") and spoofed_mask(va).sum() == va["extra_spoofed"] > 0
    assert spoofed_mask(frames[0]["truth"]["vehicles"]["B"]).sum() == 0
    assert {(r["vehicle_id"], r["seq"]) for r in rec.reports} == {(v, s) for v in "AB" for s in range(3)}
    # the double integrator moved A by the commanded velocity changes (paper eq. 11)
    vx = rec.ticks[-1]["states"]["A"][2]
    assert abs(vx - 0.2 * 9) < 1e-9


def test_sigterm_stops_the_harness_cleanly(tmp_path):
    """No router and no vehicles: the harness waits; SIGTERM ends it with a summary."""
    scen = tmp_path / "scene.yaml"
    scen.write_text(yaml.safe_dump(small_scene()))
    rec_path = tmp_path / "run.jsonl"
    port = free_port()
    router = subprocess.Popen([sys.executable, "-c", ROUTER % port], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True)
    harness = None
    try:
        assert router.stdout.readline().strip() == "up"
        harness = subprocess.Popen([str(BIN / "v2v"), "harness", str(scen), "--connect", f"tcp/127.0.0.1:{port}",
                                    "--record", str(rec_path), "--alive-timeout-s", "60"],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        seen = []
        for line in harness.stdout:  # the harness logs once its session is up
            seen.append(line)
            if "waiting up to" in line:
                break
        harness.terminate()  # SIGTERM to the PID we started
        out = "".join(seen) + harness.communicate(timeout=20)[0]
        assert harness.returncode == 3, out
    finally:
        if harness is not None:
            stop(harness)
        router.stdin.close()
        stop(router)
    rec = read_record(rec_path)
    assert rec.summary["stopped"] is True and rec.ticks == []


def test_record_reader_rejects_malformed_lines(tmp_path):
    p = tmp_path / "r.jsonl"
    p.write_text('{"type": "tick"}\n')
    with pytest.raises(ValueError, match="before the header"):
        read_record(p)
    p.write_text('{"type": "header", "name": "x"}\nnot json\n')
    with pytest.raises(ValueError, match=":2: not JSON"):
        read_record(p)
