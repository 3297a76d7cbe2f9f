"""The swarm runner on real hosts, with the router of the compose file only (needs root).

Plays ``deploy/docker-compose.yml``'s router in its own namespace, checks Docker's restart
policy is emulated (a SIGKILLed ``unless-stopped`` router comes back, a held one does not),
memory is sampled, SIGTERM stops it, and the hosts are removed.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from deploy import netns
from deploy.compose import load_compose, plan_hosts
from deploy.runner import ROUTER_PORT, Swarm, restart_wanted

REPO = Path(__file__).resolve().parents[2]


def test_restart_policies_like_docker() -> None:
    assert restart_wanted("on-failure", 1) and restart_wanted("on-failure", -9)
    assert not restart_wanted("on-failure", 0) and not restart_wanted("no", 1)
    assert restart_wanted("unless-stopped", 0) and restart_wanted("always", 0)


@pytest.mark.netns
@pytest.mark.skipif(not netns.is_root(), reason="needs root for network namespaces")
def test_router_host_restart_policy_and_cleanup(tmp_path: Path) -> None:
    plans = [p for p in plan_hosts(load_compose(REPO / "deploy/docker-compose.yml"), {"vehicle": 1})
             if p.service == "router"]
    sw = Swarm(plans, tmp_path, REPO)
    with sw:
        sw.start_all()
        router = sw.procs["router"]
        first = router.pid
        sw.signal("router", signal.SIGKILL)           # a crash: the policy restarts it
        t_end = time.monotonic() + 10
        while router.starts < 2 and time.monotonic() < t_end:
            sw.supervise()
            time.sleep(0.05)
        assert router.starts == 2 and router.pid != first and router.crashes
        sw.wait_port(router, ROUTER_PORT, 10)
        sw.signal("router", signal.SIGKILL, expect_exit=True, hold=True)  # docker kill: stays down
        for _ in range(20):
            sw.supervise()
            time.sleep(0.05)
        assert router.starts == 2 and not router.alive() and len(router.crashes) == 1
        sw.start("router")
        sw.wait_port(router, ROUTER_PORT, 10)
        sw.supervise()
        assert router.max_rss_mb > 10
        assert sw.stop_all() == []
        assert router.popen.returncode == 0
        tag = sw.topo.tag
    assert sw.topo is None
    assert f"v2v-{tag}" not in netns.sh(["ip", "netns", "list"]).stdout
