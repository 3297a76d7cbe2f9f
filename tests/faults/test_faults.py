"""The network-fault suite (issue 7) on real isolated hosts, through the swarm runner.

Every case plays ``scenarios/faults/neo-swarm.yaml`` (NEO on A; neighbours B and C; 8 s,
realtime) from ``deploy/docker-compose.yml`` on fresh namespaces, injects one fault and
asserts from the run record: no crash or hang of any process, no collision, the victim's
verdicts during the fault are UNVERIFIED or correct (never a wrong class, never NONE under
attack), correct again within 1.5 s after the fault ends, and every process's RSS bounded (for the
cases in ``KNOWN_LIVENESS``, an open issue, hangs and recovery are reported, not asserted).
Network faults hit only the V2V links; the sensor bus keeps delivering frames. The secure
variant (mutual TLS + ACL on both routers) plays the partition. Needs root; skipped (with
the reason) if ``v2v vehicle`` or ``v2v harness`` is missing. About 20 s per case, 8 cases.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import warnings
from pathlib import Path

import pytest

from deploy import netns
from deploy.suite import BY_NAME, SUITE, run_case
from deploy.swarm import build_config
from services.cli import COMMANDS

REPO = Path(__file__).resolve().parents[2]
MISSING = [c for c in ("vehicle", "harness") if importlib.util.find_spec(COMMANDS[c]) is None]

pytestmark = [
    pytest.mark.netns, pytest.mark.integration,
    pytest.mark.skipif(not netns.is_root(), reason="needs root for network namespaces"),
    pytest.mark.skipif(bool(netns.tools_missing()), reason=f"missing tools {netns.tools_missing()}"),
    pytest.mark.skipif(bool(MISSING), reason=f"v2v {' and '.join(MISSING)} not in this checkout yet"),
]


@pytest.fixture(scope="module")
def suite_config(tmp_path_factory: pytest.TempPathFactory):
    return _config(tmp_path_factory.mktemp("swarm"))


def _config(out: Path, secure: bool = False):
    args = argparse.Namespace(compose=str(REPO / "deploy/docker-compose.yml"), vehicles=None,
                              scenario=None, secure=secure, profile=[], rss_limit_mb=1500.0, out=str(out))
    return build_config(args, REPO)


# One retry: each case is a real 8 s realtime run of 3 vehicles + harness + 2 routers on
# a 2-core machine, where a scheduler hiccup can make a frame late; a case must pass one
# whole run, and failing twice fails the test.
@pytest.mark.flaky(reruns=1, reruns_delay=2)
@pytest.mark.timeout(150)
@pytest.mark.parametrize("case", SUITE, ids=[c.name for c in SUITE])
def test_fault(case, suite_config) -> None:
    _assert_rules(case, run_case(case, suite_config))


@pytest.mark.timeout(150)
def test_secure_partition(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The secure swarm (mTLS on both buses, ACL on both routers, signed messages) under the
    V2V partition: the same rules."""
    monkeypatch.setenv("V2V_CERTS", str(tmp_path / "certs"))
    cfg = _config(tmp_path / "swarm", secure=True)
    assert cfg.certs == tmp_path / "certs" and all("--secure" in p.argv for p in cfg.plans)
    case = BY_NAME["partition-3s"]
    _assert_rules(case, run_case(case, cfg))


#: Cases whose liveness (hangs, recovery) is a known, open issue: reported, not asserted.
#: Their safety rules (no crash, no collision, no wrong verdict, no wrong all-clear) still are.
#: (bandwidth-6mbit was one until its cause was fixed: a BLOCK query/reply on the saturated
#: V2V link stalled zenoh's one transmit thread, and with it the sensor-bus session; see
#: services/zconfig.py.)
KNOWN_LIVENESS: dict[str, str] = {}


def _assert_rules(case, s) -> None:
    print(json.dumps(s.row()))
    assert s.frames > 0, s.problems
    assert not s.crashes, s.problems
    assert s.collisions == 0, s.problems
    assert s.wrong_all_clear == 0, s.problems
    assert s.wrong_verdicts == 0, s.problems
    if case.name in KNOWN_LIVENESS:
        if s.hangs or not s.ok:
            warnings.warn(f"{case.name}: liveness not asserted ({KNOWN_LIVENESS[case.name]}): {s.problems}")
        return
    assert not s.hangs, s.problems
    if case.duration_s is not None:
        assert s.recovery_s is not None and s.recovery_s <= 1.5, s.problems
    assert s.ok, s.problems
