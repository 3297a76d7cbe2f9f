"""The V2V link's loss tuning (issue 7, loss-30pct): declared once, played the same way.

The compose file sets the TCP retransmission-timeout floor of every host on the V2V link
(``sysctls: net.ipv4.tcp_rto_min_us``), the namespace runner applies a service's
``sysctls:`` in its namespace as the Docker engine does, and every connecting zenoh session
retries a stuck link handshake after a short open timeout.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from deploy import netns
from deploy.compose import ComposeError, load_compose, plan_hosts
from deploy.runner import Swarm
from services.zconfig import OPEN_TIMEOUT_MS, ZenohSettings, build_config

REPO = Path(__file__).resolve().parents[2]
RTO_MIN = ("net.ipv4.tcp_rto_min_us", "20000")


def _plans(profiles: tuple[str, ...] = ()):
    return plan_hosts(load_compose(REPO / "deploy/docker-compose.yml"), {"vehicle": 3}, profiles)


def test_every_v2v_host_gets_the_rto_floor_and_no_other_host() -> None:
    plans = _plans(("bridge",))
    for p in plans:
        on_v2v = "v2v" in p.networks
        assert (RTO_MIN in p.sysctls) == on_v2v, (p.hostname, p.networks, p.sysctls)


def test_compose_sysctls_only_namespaced_net_keys(tmp_path: Path) -> None:
    def load(sysctls: str):
        f = tmp_path / "c.yml"
        f.write_text(f"services:\n  a:\n    image: eclipse/zenoh:1.10.2\n    sysctls: {sysctls}\n")
        return load_compose(f).services["a"].sysctls

    assert load("{net.ipv4.tcp_rto_min_us: 20000}") == (RTO_MIN,)
    assert load('["net.core.somaxconn=1024"]') == (("net.core.somaxconn", "1024"),)
    for bad in ("{kernel.pid_max: 100000}", "{vm.swappiness: 1}", '{net.ipv4.tcp_rto_min_us: ""}'):
        with pytest.raises(ComposeError, match="sysctls"):
            load(bad)


def test_secure_overlay_keeps_the_sysctls() -> None:
    base = REPO / "deploy/docker-compose.yml"
    project = load_compose(base, {"V2V_VEHICLES": "A,B,C"}, (base.with_name("docker-compose.secure.yml"),))
    assert RTO_MIN in project.services["vehicle"].sysctls and RTO_MIN in project.services["router"].sysctls


def test_connecting_sessions_retry_a_stuck_handshake() -> None:
    client = build_config(ZenohSettings(connect=("tcp/127.0.0.1:7447",)))
    assert client.get_json("transport/unicast/open_timeout") == str(OPEN_TIMEOUT_MS)
    assert OPEN_TIMEOUT_MS < 1000  # shorter than the kernel's SYN retransmission timeout


@pytest.mark.netns
@pytest.mark.skipif(not netns.is_root(), reason="needs root for network namespaces")
@pytest.mark.skipif(bool(netns.tools_missing()), reason=f"missing tools {netns.tools_missing()}")
def test_runner_applies_sysctls_in_each_namespace_only(tmp_path: Path) -> None:
    if not Path("/proc/sys/net/ipv4/tcp_rto_min_us").exists():
        pytest.skip("kernel without net.ipv4.tcp_rto_min_us (Linux < 6.11)")
    machine = Path("/proc/sys/net/ipv4/tcp_rto_min_us").read_text().strip()
    with Swarm(_plans(), tmp_path, REPO) as sw:
        for pr in sw.procs.values():
            got = netns.ns_exec(pr.host.ns, ["sysctl", "-n", RTO_MIN[0]]).stdout.strip()
            assert got == (RTO_MIN[1] if "v2v" in pr.plan.networks else "200000"), pr.name
    assert Path("/proc/sys/net/ipv4/tcp_rto_min_us").read_text().strip() == machine
