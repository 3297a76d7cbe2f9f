"""The compose files are the swarm's single source of truth: check they hang together.

No Docker engine is needed: the files are parsed (PyYAML, as ``v2v swarm`` does), every
service's command must be a ``v2v`` subcommand the CLI parses, and the router configs
(json5) must agree with the ports and endpoints the services use: vehicles reach the V2V
router on ``v2v`` and the sensor-bus router on ``sensors``, the harness only the latter.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
from pathlib import Path

import json5
import pytest

from deploy.compose import ComposeError, interpolate, load_compose, merge_service, plan_hosts
from deploy.identity import id_for_replica, parse_ptr_answer, ptr_query, replica_index, resolve_vehicle_id
from services.cli import COMMANDS, build_parser

REPO = Path(__file__).resolve().parents[2]
BASE = REPO / "deploy/docker-compose.yml"
SECURE = REPO / "deploy/docker-compose.secure.yml"
EP_RE = re.compile(r"^(tcp|tls)/([A-Za-z0-9_.-]+):(\d+)$")


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What the secure override mounts at /certs (made as ``v2v swarm --secure`` makes it)."""
    from deploy.secure_setup import prepare

    d = tmp_path_factory.mktemp("certs")
    prepare(d, ["A", "B", "C"])
    return d


def _project(secure: bool = False, certs: Path | None = None):
    return load_compose(BASE, {"V2V_CERTS": str(certs)} if certs else {}, (SECURE,) if secure else ())


def _router_configs(project) -> dict[str, dict]:
    out = {}
    for s in project.services.values():
        if s.is_zenoh_router:
            cfg = s.host_path(s.command[s.command.index("-c") + 1])
            out[s.name] = json5.loads(Path(cfg).read_text())
    return out


def test_zenoh_image_is_pinned_to_the_python_package_version() -> None:
    version = importlib.metadata.version("eclipse-zenoh")
    images = [s.image for s in _project().services.values() if s.is_zenoh_router]
    assert len(images) == 3 and all(i == f"eclipse/zenoh:{version}" for i in images), (images, version)


@pytest.mark.parametrize("secure", [False, True])
def test_router_configs_listen_7447_no_multicast_short_lease(secure: bool, certs: Path) -> None:
    project = _project(secure, certs)
    cfgs = _router_configs(project)
    assert set(cfgs) == {"router", "sensor-router", "router-b"}
    for name, cfg in cfgs.items():
        assert cfg["mode"] == "router"
        assert cfg["listen"]["endpoints"] == [f"{'tls' if secure else 'tcp'}/0.0.0.0:7447"], name
        assert cfg["scouting"]["multicast"]["enabled"] is False, name
        assert cfg["transport"]["link"]["tx"]["lease"] == 500, name
        assert "connect" not in cfg or name == "router-b", name  # the two buses stay apart
        if secure:
            assert cfg["transport"]["link"]["tls"]["enable_mtls"] is True
            assert cfg["access_control"]["enabled"] and cfg["access_control"]["default_permission"] == "deny"
    if not secure:  # the bridged router connects to the first one's listen port, by service name
        assert cfgs["router-b"]["connect"]["endpoints"] == ["tcp/router:7447"]
    published = {n: {p.split(":")[-1] for p in project.services[n].ports} for n in ("router", "sensor-router")}
    assert published == {"router": {"7447"}, "sensor-router": {"7447"}}


def _endpoints(plan) -> dict[str, list[str]]:
    """The endpoints a service uses, by the bus they are for (v2v / sensors)."""
    out: dict[str, list[str]] = {"v2v": [], "sensors": []}
    env, argv = plan.environment, plan.argv
    flag_bus = {"--connect": "sensors" if plan.service == "harness" else "v2v", "--sim-connect": "sensors"}
    if plan.service == "vehicle":
        out["v2v"].append(env["V2V_CONNECT"])
        out["sensors"].append(env["V2V_SIM_CONNECT"])
    else:
        out["sensors"].append(env["V2V_CONNECT"])
    for i, a in enumerate(argv[:-1]):
        if a in flag_bus:
            out[flag_bus[a]].append(argv[i + 1])
    return out


@pytest.mark.parametrize("secure", [False, True])
def test_every_endpoint_names_a_router_of_its_bus_on_its_listen_port(secure: bool, certs: Path) -> None:
    project = _project(secure, certs)
    cfgs = _router_configs(project)
    routers = {n: project.services[n].networks for n in cfgs}
    listen_port = {n: c["listen"]["endpoints"][0].rsplit(":", 1)[1] for n, c in cfgs.items()}
    scheme = "tls" if secure else "tcp"
    plans = [p for p in plan_hosts(project, {"vehicle": 2}) if p.service not in cfgs]
    assert {p.service for p in plans} == {"harness", "vehicle"}
    for plan in plans:
        for bus, eps in _endpoints(plan).items():
            assert eps or (plan.service == "harness" and bus == "v2v"), (plan.service, bus)
            for ep in eps:
                m = EP_RE.match(ep)
                assert m, (plan.service, ep)
                name = m.group(2)
                assert m.group(1) == scheme and name in routers, (plan.service, ep)
                assert bus in routers[name] and bus in plan.networks, (plan.service, bus, ep)
                assert m.group(3) == listen_port[name], (plan.service, ep)


@pytest.mark.parametrize("secure", [False, True])
def test_every_service_command_is_a_v2v_subcommand(secure: bool, certs: Path) -> None:
    parser = build_parser()
    for plan in plan_hosts(_project(secure, certs), {"vehicle": 2}, ("bridge",)):
        sub = plan.argv[0]
        assert sub in COMMANDS, (plan.service, plan.argv)
        if importlib.util.find_spec(COMMANDS[sub]) is None:
            pytest.skip(f"v2v {sub} ({COMMANDS[sub]}) is not in this checkout yet")
        args = parser.parse_args(list(plan.argv))  # SystemExit on an unknown option
        if secure:
            assert args.secure and Path(args.certs) == certs, plan.argv
            if sub == "router":
                assert Path(args.acl).name == "router-secure.json5"


def test_two_networks_v2v_and_sensors() -> None:
    project = _project()
    assert project.networks == ("v2v", "sensors")
    nets = {n: s.networks for n, s in project.services.items()}
    assert nets == {"router": ("v2v",), "router-b": ("v2v",), "sensor-router": ("sensors",),
                    "harness": ("sensors",), "vehicle": ("v2v", "sensors")}


def test_services_restart_healthcheck() -> None:
    s = _project().services
    for r in ("router", "sensor-router"):
        assert s[r].restart == "unless-stopped" and s[r].healthcheck
    assert s["vehicle"].restart == "on-failure" and s["harness"].restart == "no"
    assert {"router", "sensor-router"} <= set(s["vehicle"].depends_on)
    assert s["harness"].depends_on == ("sensor-router",)
    assert s["vehicle"].hostname is None  # replicas are named <project>-vehicle-N


def test_secure_zenohd_config_is_tls_with_the_generated_acl(certs: Path) -> None:
    from deploy.secure_setup import TEMPLATE

    cfg = json5.loads((certs / "router-secure.json5").read_text())
    acl = json5.loads((certs / "acl.json5").read_text())["access_control"]
    assert cfg["access_control"] == acl
    assert {k: v for k, v in cfg.items() if k != "access_control"} == json5.loads(TEMPLATE.read_text())
    subjects = {n for s in acl["subjects"] for n in s["cert_common_names"]}
    assert subjects == {"A", "B", "C", "harness", "router"}


def test_scaled_replicas_get_compose_names_and_map_to_scenario_ids() -> None:
    plans = [p for p in plan_hosts(_project(), {"vehicle": 3}) if p.service == "vehicle"]
    assert [p.hostname for p in plans] == ["v2v-vehicle-1", "v2v-vehicle-2", "v2v-vehicle-3"]
    ids = [resolve_vehicle_id(None, {}, p.hostname, ["A", "B", "C"], reverse_lookup=False) for p in plans]
    assert ids == ["A", "B", "C"]


def test_identity_order_and_errors() -> None:
    assert resolve_vehicle_id("X", {"V2V_VEHICLE_ID": "Y"}, "deploy-vehicle-1", ["A"]) == "X"
    assert resolve_vehicle_id(None, {"V2V_VEHICLE_ID": "Y"}, "deploy-vehicle-1", ["A"]) == "Y"
    assert replica_index("deploy_vehicle_12") == 12 and replica_index("harness") is None
    assert replica_index("deploy-vehicle-2.deploy_v2v") == 2
    with pytest.raises(ValueError, match="has 1"):
        id_for_replica(2, ["A"])
    with pytest.raises(ValueError, match="hostname is 'abc123'"):
        resolve_vehicle_id(None, {}, "abc123", ["A"], reverse_lookup=False)


def test_ptr_answer_round_trip() -> None:
    q = ptr_query("172.18.0.5", 0x1234)
    name = b"".join(bytes([len(x)]) + x for x in (b"v2v-vehicle-2", b"v2v_v2v")) + b"\0"
    answer = bytearray(q)
    answer[2:4] = b"\x81\x80"
    answer[6:8] = b"\x00\x01"
    answer += b"\xc0\x0c" + b"\x00\x0c\x00\x01\x00\x00\x02\x58" + len(name).to_bytes(2, "big") + name
    assert parse_ptr_answer(bytes(answer), 0x1234) == "v2v-vehicle-2.v2v_v2v"
    assert parse_ptr_answer(bytes(answer), 0x9999) is None


def test_interpolation_and_merge_like_compose() -> None:
    env = {"A": "1", "E": ""}
    assert interpolate("${A}-$A-${B:-d}-${E:-d}-${E-d}-$$A", env) == "1-1-d-d--$A"
    merged = merge_service({"environment": {"X": "1"}, "volumes": ["a:/t"], "command": ["x"]},
                           {"environment": ["Y=2"], "volumes": ["b:/t", "c:/u"], "command": ["y"]})
    assert merged == {"environment": {"X": "1", "Y": "2"}, "volumes": ["b:/t", "c:/u"], "command": ["y"]}


def test_bad_compose_files_are_refused_with_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "c.yml"
    bad.write_text("services:\n  a:\n    image: redis\n")
    with pytest.raises(ComposeError, match="services.a: image 'redis'"):
        plan_hosts(load_compose(bad), {})
    bad.write_text("services:\n  a:\n    build: .\n    depends_on: [b]\n")
    with pytest.raises(ComposeError, match="unknown service 'b'"):
        load_compose(bad)
    bad.write_text("services:\n  a:\n    build: .\n    networks: [x]\nnetworks:\n  y: {}\n")
    with pytest.raises(ComposeError, match="not declared"):
        load_compose(bad)
