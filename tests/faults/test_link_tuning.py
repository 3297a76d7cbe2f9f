"""The V2V link's loss tuning (issue 7, loss-30pct): declared once, played the same way.

The compose file sets the TCP retransmission-timeout floor of every host on the V2V link
(``sysctls: net.ipv4.tcp_rto_min_us``), the namespace runner applies a service's
``sysctls:`` in its namespace as the Docker engine does, and every connecting zenoh session
retries a stuck link handshake after a short open timeout.

Saturation tuning (bandwidth-6mbit): every zenoh session of a process shares one transmit
thread, so the V2V sessions (vehicles' and V2V routers') bound how long a BLOCK message may
wait for queue space below the lease, and interactive queues hold bursts of express
queries/replies (which are DROP, never BLOCK). The sensor bus keeps zenoh's defaults.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from deploy import netns
from deploy.compose import ComposeError, load_compose, plan_hosts
from deploy.runner import Swarm
import json5

from services.zconfig import (INTERACTIVE_QUEUE_BATCHES, OPEN_TIMEOUT_MS, ZenohSettings, build_config,
                              v2v_block_close_ms)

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


BLOCK_KEY = "transport/link/tx/queue/congestion_control/block/wait_before_close"


def test_v2v_sessions_bound_block_waits_below_the_lease() -> None:
    lease = 500
    v2v = build_config(ZenohSettings(connect=("tcp/127.0.0.1:7447",), lease_ms=lease,
                                     block_close_ms=v2v_block_close_ms(lease)))
    assert int(v2v.get_json(BLOCK_KEY)) == 1000 * v2v_block_close_ms(lease) < 1000 * lease
    sensor = build_config(ZenohSettings(connect=("tcp/127.0.0.1:7447",), lease_ms=lease))
    assert int(sensor.get_json(BLOCK_KEY)) == 5_000_000  # zenoh's default, untouched
    for cfg in (v2v, sensor):
        assert int(cfg.get_json("transport/link/tx/queue/size/interactive_high")) == INTERACTIVE_QUEUE_BATCHES
    with pytest.raises(ValueError, match="block_close_ms"):
        ZenohSettings(connect=("tcp/127.0.0.1:7447",), lease_ms=lease, block_close_ms=lease)


@pytest.mark.parametrize("name", ["router", "router-b"])
def test_v2v_router_files_bound_block_waits_below_their_lease(name: str) -> None:
    tx = json5.loads((REPO / f"deploy/zenoh/{name}.json5").read_text())["transport"]["link"]["tx"]
    assert tx["queue"]["congestion_control"]["block"]["wait_before_close"] < 1000 * tx["lease"]
    assert tx["queue"]["size"]["interactive_high"] == INTERACTIVE_QUEUE_BATCHES


def test_vehicle_cli_bounds_only_the_v2v_session(monkeypatch: pytest.MonkeyPatch) -> None:
    import argparse

    from services.node import cli, node

    seen = {}

    class FakeNode:
        def __init__(self, brain, settings, **kw):
            seen["settings"] = settings

        def stop(self):
            pass

        def run(self):
            return 0

    monkeypatch.setattr(node, "VehicleNode", FakeNode)
    monkeypatch.setattr(cli.signal, "signal", lambda *a: None)
    monkeypatch.setattr(cli.sys, "setswitchinterval", lambda s: None)
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    args = p.parse_args(["--id", "A", "--connect", "tcp/10.0.0.1:7447", "--sim-connect", "tcp/10.0.0.2:7447"])
    assert cli.run(args) == 0
    s = seen["settings"]
    assert s.zenoh.block_close_ms == v2v_block_close_ms(s.zenoh.lease_ms)
    assert s.sim_zenoh is not None and s.sim_zenoh.block_close_ms is None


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
