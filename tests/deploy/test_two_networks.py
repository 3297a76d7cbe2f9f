"""Two compose networks on isolated hosts: a vehicle has a V2V and a sensor-bus interface,
and network faults on its V2V interface leave the sensor bus alone.

The hosts-file rule is pure (checked without root); the rest builds a real topology
(needs root): routers ``router`` (v2v) and ``sensor-router`` (sensors), one vehicle on both.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from deploy import netns
from deploy.faults import BandwidthCap, LinkDown, Loss, Partition
from deploy.netns import Host, Iface, hosts_file

PY = sys.executable
LISTEN = ("import socket, time; s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1); "
          "s.bind(('0.0.0.0', 7447)); s.listen(16); s.settimeout(0.2); t = time.time() + 60\n"
          "while time.time() < t:\n    try: s.accept()[0].close()\n    except OSError: pass")


def _host(name: str, *ifaces: tuple[str, str]) -> Host:
    return Host(name, f"ns-{name}", tuple(Iface(n, f"eth{k}", a, f"v{name}{k}") for k, (n, a) in enumerate(ifaces)))


def test_hosts_file_resolves_like_per_network_dns() -> None:
    r = _host("router", ("v2v", "10.77.1.10"))
    s = _host("sensor-router", ("sensors", "10.78.1.11"))
    v = _host("vehicle-1", ("v2v", "10.77.1.12"), ("sensors", "10.78.1.12"))
    h = _host("harness", ("sensors", "10.78.1.13"))
    hosts = [r, s, v, h]
    assert hosts_file(v, hosts).split("\n")[1:-1] == [
        "10.77.1.10 router", "10.78.1.11 sensor-router", "10.77.1.12 vehicle-1", "10.78.1.13 harness"]
    assert "router" not in hosts_file(h, hosts).replace("sensor-router", "")  # no shared network
    assert "10.78.1.12 vehicle-1" in hosts_file(h, hosts)  # the vehicle by its sensor address
    assert v.iface("sensors").dev == "eth1" and v.addr == "10.77.1.12"
    with pytest.raises(KeyError, match="not on network"):
        r.iface("sensors")


def _reaches(host: Host, name: str) -> bool:
    probe = f"import socket, sys; socket.create_connection(({name!r}, 7447), 0.7).close()"
    return netns.ns_exec(host.ns, [PY, "-c", probe], check=False).returncode == 0


@pytest.mark.netns
@pytest.mark.skipif(not netns.is_root(), reason="needs root for network namespaces")
@pytest.mark.skipif(bool(netns.tools_missing()), reason=f"missing tools {netns.tools_missing()}")
def test_faults_on_the_v2v_interface_spare_the_sensor_bus(tmp_path: Path) -> None:
    topo = netns.Topology.create([("router", (), ("v2v",)), ("sensor-router", (), ("sensors",)),
                                  ("vehicle", (), ("v2v", "sensors"))], networks=("v2v", "sensors"))
    procs = []
    try:
        r, s, v = topo.host("router"), topo.host("sensor-router"), topo.host("vehicle")
        assert [i.dev for i in v.ifaces] == ["eth0", "eth1"]
        assert v.iface("v2v").addr.startswith("10.77.") and v.iface("sensors").addr.startswith("10.78.")
        assert len(topo.bridges) == 2
        procs = [netns.run_in(h, [PY, "-c", LISTEN], log_path=tmp_path / f"{h.name}.log") for h in (r, s)]
        time.sleep(0.8)
        assert _reaches(v, "router") and _reaches(v, "sensor-router")
        assert not _reaches(r, "sensor-router")  # the buses are separate networks
        dev = v.iface("v2v").dev
        for fault in (Partition(v.ns, (r.addr,), dev=dev), LinkDown(v.ns, dev), Loss(v.ns, 1.0, dev=dev)):
            with fault:
                assert not _reaches(v, "router"), fault
                assert _reaches(v, "sensor-router"), fault
            assert _reaches(v, "router"), f"{fault} not healed"
        cap = BandwidthCap(((v.ns, dev), (None, v.iface("v2v").veth_host)), rate_mbit=6.0)
        with cap:
            show = lambda d: netns.ns_exec(v.ns, ["tc", "qdisc", "show", "dev", d]).stdout  # noqa: E731
            assert " tbf " in show(dev) and " tbf " not in show(v.iface("sensors").dev)
    finally:
        for p in procs:
            p.kill()
            p.wait(5)
        problems = topo.destroy()
    assert not problems
    listing = netns.sh(["ip", "-br", "link"]).stdout
    assert not any(b in listing for b in topo.bridges)
