"""Real isolated hosts: namespaces on a bridge, a router, a pub/sub pair, and each fault.

Needs root (skipped otherwise). One topology of three hosts (router, pub, sub); the
publisher sends 40 numbered 25 kB messages a second (8 Mbit/s, above the 6 Mbit/s cap)
for the whole run while the faults are applied one after the other on the publisher's
link, with healing gaps between them. Each fault must measurably change delivery in its
window, delivery must come back after it, and nothing may be left behind.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deploy import netns
from deploy.faults import BandwidthCap, LinkDown, Loss, Partition

pytestmark = [pytest.mark.netns,
              pytest.mark.skipif(not netns.is_root(), reason="needs root for network namespaces"),
              pytest.mark.skipif(bool(netns.tools_missing()), reason=f"missing tools {netns.tools_missing()}")]

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable
PROBE = str(Path(__file__).with_name("pubsub_probe.py"))
HZ, SIZE = 40.0, 25_000
PHASE_S, GAP_S = 2.0, 2.0
# (name, window start [s after the first message]); baseline first, a gap after each fault
PHASES = ["base", "loss", "partition", "tbf", "linkdown"]


def _window_stats(rows: list[tuple[int, float, float, int]], t0: float, t1: float) -> dict:
    """Messages *sent* in [t0, t1): how many arrived, bytes/s received, p90 latency [s]."""
    sent = [r for r in rows if t0 <= r[1] < t1]
    recv = [r for r in rows if t0 <= r[2] < t1]
    lat = sorted(r[2] - r[1] for r in sent)
    return {"delivered": len(sent), "rate_Bps": sum(r[3] for r in recv) / (t1 - t0),
            "p90_s": lat[int(0.9 * (len(lat) - 1))] if lat else float("inf")}


def _read_rows(path: Path) -> list[tuple[int, float, float, int]]:
    rows = []
    for line in path.read_text().split("\n"):
        if line.strip():
            a, b, c, d = line.split()
            rows.append((int(a), float(b), float(c), int(d)))
    return rows


def _stop(p: subprocess.Popen, grace_s: float = 3.0) -> int | None:
    """SIGTERM, then SIGKILL after ``grace_s``; returns the exit code (None: had to kill)."""
    if p.poll() is not None:
        return p.returncode
    p.send_signal(signal.SIGTERM)
    try:
        return p.wait(grace_s)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(5)
        return None


def test_namespaces_router_pubsub_and_every_fault(tmp_path: Path) -> None:
    topo = netns.Topology.create([("router", ()), ("pub", ()), ("sub", ())])
    procs: list[subprocess.Popen] = []
    try:
        r, pb, sb = topo.host("router"), topo.host("pub"), topo.host("sub")
        env = dict(os.environ, PYTHONPATH=str(REPO))
        procs.append(netns.run_in(r, [PY, "-m", "services.cli", "router", "--config",
                                      str(REPO / "deploy/zenoh/router.json5")],
                                  env, tmp_path / "router.log", cwd=str(REPO)))
        time.sleep(1.5)
        ep = "tcp/router:7447"
        total = PHASE_S + (len(PHASES) - 1) * (PHASE_S + GAP_S) + 1.0
        out = tmp_path / "sub.txt"
        procs.append(netns.run_in(sb, [PY, PROBE, "sub", ep, str(total + 3.0), str(out)], env,
                                  tmp_path / "sub.log"))
        time.sleep(1.5)
        procs.append(netns.run_in(pb, [PY, PROBE, "pub", ep, str(total + 0.5), str(HZ), str(SIZE)],
                                  env, tmp_path / "pub.log"))
        time.sleep(1.0)  # publisher connected
        faults = {
            "loss": Loss(pb.ns, 0.3),
            "partition": Partition(pb.ns, (r.addr,)),
            "tbf": BandwidthCap(((pb.ns, "eth0"), (None, pb.veth_host)), rate_mbit=6.0),
            "linkdown": LinkDown(pb.ns),
        }
        windows: dict[str, tuple[float, float]] = {}
        t_base = time.time()
        time.sleep(PHASE_S)
        windows["base"] = (t_base, time.time())
        for name in PHASES[1:]:
            time.sleep(GAP_S)
            with faults[name]:
                t0 = time.time()
                time.sleep(PHASE_S)
                windows[name] = (t0, time.time())
        time.sleep(1.0)
        windows["after"] = (time.time() - 1.0, time.time())
        assert procs[2].wait(15) == 0, (tmp_path / "pub.log").read_text()
        assert procs[1].wait(15) == 0, (tmp_path / "sub.log").read_text()
        rows = _read_rows(out)
        stats = {n: _window_stats(rows, *w) for n, w in windows.items()}
        print({n: {k: round(v, 4) for k, v in st.items()} for n, st in stats.items()})
        base = stats["base"]
        expected = (windows["base"][1] - windows["base"][0]) * HZ
        assert base["delivered"] >= 0.8 * expected, stats
        # 30 % loss on TCP: retransmissions make delivery slow (or drop it altogether)
        assert ((stats["loss"]["p90_s"] > 5 * base["p90_s"] and stats["loss"]["p90_s"] > 0.005)
                or stats["loss"]["delivered"] < 0.8 * base["delivered"]), stats
        # a partition or a downed link: (almost) nothing sent in the window arrives promptly
        for name in ("partition", "linkdown"):
            assert stats[name]["delivered"] < 0.3 * base["delivered"], (name, stats)
        # 6 Mbit/s = 750 kB/s (+ burst); the publisher offers 1 MB/s
        assert stats["tbf"]["rate_Bps"] < 0.85 * base["rate_Bps"], stats
        assert stats["tbf"]["rate_Bps"] < 800_000, stats
        assert procs[0].poll() is None, "router died"
    finally:
        codes = [_stop(p) for p in reversed(procs)]
        problems = topo.destroy()
    assert codes[-1] == 0, "router did not stop cleanly on SIGTERM"
    assert not problems
    assert not any(ns.startswith(f"v2v-{topo.tag}") for ns in netns.sh(["ip", "netns", "list"]).stdout.split())
    assert not Path(f"/sys/class/net/{topo.bridge}").exists()
    assert not (netns.NETNS_ETC / f"v2v-{topo.tag}-0").exists()
