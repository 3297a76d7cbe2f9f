"""Which link or process each fault of the suite hits (pure: hosts are plain records).

Network faults act on the V2V interface only (the vehicles' and routers' ``v2v`` links),
never on the sensor bus; process faults hit a neighbour or the V2V router, never the
sensor-bus router or the harness.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from deploy import faults as F
from deploy.compose import load_compose, plan_hosts
from deploy.netns import Host, Iface
from deploy.runner import Proc, Swarm
from deploy.suite import BY_NAME, SuiteConfig, clock_router, make_fault

REPO = Path(__file__).resolve().parents[2]
NETS = ("v2v", "sensors")


@pytest.fixture()
def swarm(tmp_path: Path):
    plans = plan_hosts(load_compose(REPO / "deploy/docker-compose.yml"), {"vehicle": 3})
    sw = Swarm(plans, tmp_path, REPO)
    for i, p in enumerate(plans):
        ifaces = tuple(Iface(n, f"eth{k}", f"10.{77 + NETS.index(n)}.9.{10 + i}", f"vt{NETS.index(n)}h{i}")
                       for k, n in enumerate(p.networks))
        sw.procs[p.hostname] = Proc(p, Host(p.hostname, f"ns{i}", ifaces), [], {}, tmp_path / "x.log")
    cfg = SuiteConfig(tuple(plans), REPO, tmp_path, ("A", "B", "C"), "A", 8.0)
    return sw, cfg


def _v2v(sw, name: str) -> Iface:
    return sw.procs[name].host.iface("v2v")


def test_network_faults_hit_only_v2v_links(swarm) -> None:
    sw, cfg = swarm
    for name, p in (("loss-10pct", 0.1), ("loss-30pct", 0.3)):
        loss = make_fault(BY_NAME[name], sw, cfg)  # the victim A = replica 1 (host 3: after routers, harness)
        assert isinstance(loss, F.Loss) and (loss.ns, loss.dev, loss.probability) == ("ns3", "eth0", p)
    cap = make_fault(BY_NAME["bandwidth-6mbit"], sw, cfg)
    v2v_hosts = ["router", "v2v-vehicle-1", "v2v-vehicle-2", "v2v-vehicle-3"]
    assert set(cap.links) == {(sw.procs[h].host.ns, "eth0") for h in v2v_hosts} | {
        (None, _v2v(sw, h).veth_host) for h in v2v_hosts}
    assert cap.rate_mbit == 6.0
    part = make_fault(BY_NAME["partition-3s"], sw, cfg)
    assert part.ns == "ns3" and part.dev == "eth0"
    assert set(part.peers) == {_v2v(sw, h).addr for h in ("router", "v2v-vehicle-2", "v2v-vehicle-3")}
    assert all(a.startswith("10.77.") for a in part.peers)
    down = make_fault(BY_NAME["link-down-3s"], sw, cfg)
    assert (down.ns, down.dev) == ("ns3", "eth0")


def test_process_faults_hit_a_neighbour_or_the_v2v_router(swarm, monkeypatch) -> None:
    sw, cfg = swarm
    sent: list[tuple[str, int]] = []
    monkeypatch.setattr(sw, "signal", lambda name, sig, **kw: sent.append((name, sig)))
    make_fault(BY_NAME["neighbour-sigkill"], sw, cfg).start()
    make_fault(BY_NAME["router-restart"], sw, cfg).kill()
    assert [n for n, _ in sent] == ["v2v-vehicle-2", "router"]
    assert clock_router(sw, cfg).name == "sensor-router"
