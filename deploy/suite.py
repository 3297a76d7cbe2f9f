"""The network-fault suite: one scene with an attack per fault, played by the swarm runner.

Each :class:`FaultCase` names a fault, its target and its window in scene time. A run
(:func:`run_case`) makes fresh hosts from the compose plan, starts router, vehicles and
harness, follows the scene clock (``sim/v1/clock``, through the router, from the machine's
own bridge address) to inject and heal the fault at the right scene times, supervises
every process (restart policies, RSS), stops them, removes the hosts, and scores the run
record with :mod:`deploy.scoring`.

Topology: two compose networks, as in a car. ``v2v`` joins the V2V router(s) and the
vehicles (scans, occupied areas, neighbour queries, FDII reports, liveliness); ``sensors``
joins the sensor-bus router, the harness and the vehicles (the simulated on-board LiDAR,
state, map and the commands). Network faults hit only the vehicles' V2V interfaces, never
the sensor bus: during a partition the victim still gets its frames and must report them
UNVERIFIED (or correctly), never a wrong all-clear. Process faults hit a neighbour or the
V2V router. The runner follows the scene clock through the sensor-bus router.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from deploy import faults as F
from deploy.compose import HostPlan
from deploy.runner import ROUTER_PORT, Proc, Swarm, is_router
from deploy.scoring import FaultScore, collisions, frame_verdicts, report_lag_s, score

KINDS = ("none", "loss", "bandwidth", "partition", "sigkill", "sigstop", "router_restart", "link_down")


@dataclass(frozen=True)
class FaultCase:
    """One fault of the suite: ``kind`` with ``param`` during ``[start_s, start_s + duration_s]``
    of scene time (``duration_s`` None: until the end of the run)."""

    name: str
    kind: str
    param: float = 0.0
    start_s: float = 2.0
    duration_s: float | None = 3.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"fault {self.name}: kind {self.kind!r} not in {KINDS}")
        if self.start_s < 0 or (self.duration_s is not None and self.duration_s <= 0):
            raise ValueError(f"fault {self.name}: bad window {self.start_s}+{self.duration_s}")


SUITE: tuple[FaultCase, ...] = (
    FaultCase("loss-10pct", "loss", 0.10),
    FaultCase("loss-30pct", "loss", 0.30),
    FaultCase("bandwidth-6mbit", "bandwidth", 6.0),
    FaultCase("partition-3s", "partition"),
    FaultCase("neighbour-sigkill", "sigkill", start_s=3.0, duration_s=None),
    FaultCase("neighbour-sigstop-3s", "sigstop"),
    FaultCase("router-restart", "router_restart", start_s=2.5, duration_s=1.0),
)
BY_NAME = {c.name: c for c in SUITE} | {"baseline": FaultCase("baseline", "none", duration_s=None),
                                        "link-down-3s": FaultCase("link-down-3s", "link_down")}


def select(spec: str) -> list[FaultCase]:
    """``all`` or comma-separated names (ValueError listing the known ones)."""
    if spec == "all":
        return list(SUITE)
    names = [n.strip() for n in spec.split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise ValueError(f"unknown faults {unknown}; known: {', '.join(BY_NAME)}")
    return [BY_NAME[n] for n in names]


class SceneClock:
    """Scene time seen by the runner: the harness clock mapped onto the wall clock.

    In realtime mode scene time advances with wall time, so the last clock sample gives an
    offset that stays valid while samples cannot arrive (router down, partitions).
    """

    def __init__(self, endpoint: str, certs: Path | None = None) -> None:
        import zenoh

        from proto.envelope import decode
        from proto.errors import WireError
        from proto.keys import SIM_CLOCK_KEY, all_vehicle_topic_wildcard
        from proto.sim import SimClock

        self._decode = lambda b: decode(b, SimClock)
        self._errors = (WireError, ValueError, TypeError)

        conf = zenoh.Config()
        for k, v in (("mode", '"client"'), ("scouting/multicast/enabled", "false"),
                     ("connect/endpoints", f'["{endpoint}"]'), ("connect/timeout_ms", "-1"),
                     ("connect/exit_on_failure", "false"), ("transport/link/tx/lease", "500"),
                     ("connect/retry", '{"period_init_ms": 100, "period_max_ms": 300}')):
            conf.insert_json5(k, v)
        if certs is not None:  # read-only observer with the harness's identity (the ACL allows it)
            import json

            tls = {"root_ca_certificate": str(certs / "ca.crt"), "enable_mtls": True,
                   "verify_name_on_connect": False,
                   "connect_certificate": str(certs / "harness" / "tls.crt"),
                   "connect_private_key": str(certs / "harness" / "tls.key")}
            conf.insert_json5("transport/link/tls", json.dumps(tls))
        self._lock = threading.Lock()
        self.origin_ns: int | None = None
        self.offset_s: float | None = None
        self.ended = False
        self.fdii_seen: dict[str, tuple[int, float]] = {}
        """vehicle id -> (FdiiReports seen on the wire, scene time of the last one)."""
        self._session = zenoh.open(conf)
        self._session.declare_subscriber(SIM_CLOCK_KEY, self._on)
        self._session.declare_subscriber(all_vehicle_topic_wildcard("fdii"), self._on_fdii)

    def _on_fdii(self, sample) -> None:
        vid = str(sample.key_expr).split("/")[3]
        now = self.now_s()
        with self._lock:
            n, _ = self.fdii_seen.get(vid, (0, 0.0))
            self.fdii_seen[vid] = (n + 1, now if now is not None else 0.0)

    def _on(self, sample) -> None:
        try:
            c = self._decode(sample.payload.to_bytes())
        except self._errors:
            return
        with self._lock:
            if self.origin_ns is None:
                self.origin_ns = c.stamp_ns
            self.offset_s = (c.stamp_ns - self.origin_ns) / 1e9 - time.time()
            self.ended = self.ended or not c.running

    def now_s(self) -> float | None:
        """Scene time [s since the first clock sample], None before the scene starts."""
        with self._lock:
            return None if self.offset_s is None else time.time() + self.offset_s

    def close(self) -> None:
        self._session.close()


@dataclass(frozen=True)
class SuiteConfig:
    """What every fault run shares (validated at start-up)."""

    plans: tuple[HostPlan, ...]
    repo: Path
    out_dir: Path
    vehicle_ids: tuple[str, ...]
    victim: str
    duration_s: float
    rss_limit_mb: float = 1500.0
    start_timeout_s: float = 60.0
    v2v_network: str = "v2v"
    """The faulted network (V2V); every other network (the sensor bus) is left alone."""
    sensor_network: str = "sensors"
    certs: Path | None = None
    """Secure mode: the certificate folder (the scene-clock observer connects as harness)."""

    def __post_init__(self) -> None:
        if self.victim not in self.vehicle_ids or len(self.vehicle_ids) < 2:
            raise ValueError(f"victim {self.victim!r} must be one of >= 2 vehicles {self.vehicle_ids}")
        for p in self.plans:
            if p.service == "vehicle" and self.v2v_network not in p.networks:
                raise ValueError(f"{p.hostname} is not on the V2V network {self.v2v_network!r}")
        if not [p for p in self.plans if is_router(p) and self.v2v_network in p.networks]:
            raise ValueError(f"no router on the V2V network {self.v2v_network!r}")
        if not [p for p in self.plans if p.service == "harness"]:
            raise ValueError("the compose plan has no harness")


def _host_of(cfg: SuiteConfig, vid: str) -> str:
    plans = [p for p in cfg.plans if p.service == "vehicle"]
    return plans[cfg.vehicle_ids.index(vid)].hostname


def _routers(sw: Swarm, network: str) -> list[Proc]:
    return [pr for pr in sw.procs.values() if is_router(pr.plan) and network in pr.plan.networks]


def clock_router(sw: Swarm, cfg: SuiteConfig) -> Proc:
    """The router the harness publishes its clock on: the one on the harness's first network."""
    harness = next(p for p in cfg.plans if p.service == "harness")
    return next(pr for pr in sw.procs.values() if is_router(pr.plan)
                and harness.networks[0] in pr.plan.networks)


def make_fault(case: FaultCase, sw: Swarm, cfg: SuiteConfig) -> F.Fault | None:
    """The fault object for ``case`` on this swarm (victim, neighbours, V2V router resolved);
    network faults act on the V2V interfaces only."""
    net = cfg.v2v_network
    victim = sw.procs[_host_of(cfg, cfg.victim)]
    neighbour = sw.procs[_host_of(cfg, next(v for v in cfg.vehicle_ids if v != cfg.victim))]
    router = _routers(sw, net)[0]
    v2v = [pr for pr in sw.procs.values() if net in pr.plan.networks]
    vic = victim.host.iface(net)
    if case.kind == "loss":
        return F.Loss(victim.host.ns, case.param, dev=vic.dev)
    if case.kind == "bandwidth":
        links = [(pr.host.ns, pr.host.iface(net).dev) for pr in v2v]
        links += [(None, pr.host.iface(net).veth_host) for pr in v2v]
        return F.BandwidthCap(tuple(links), rate_mbit=case.param)
    if case.kind == "partition":  # neighbours and the routers relaying them, on the V2V link
        peers = [pr.host.iface(net).addr for pr in v2v if pr is not victim]
        return F.Partition(victim.host.ns, tuple(peers), dev=vic.dev)
    if case.kind == "link_down":
        return F.LinkDown(victim.host.ns, vic.dev)
    if case.kind == "sigkill":
        return F.Restart(lambda: sw.signal(neighbour.name, signal.SIGKILL, expect_exit=True), lambda: None)
    if case.kind == "sigstop":
        return F.Freeze(neighbour.pid)
    if case.kind == "router_restart":
        def restart() -> None:
            sw.start(router.name)
            sw.wait_port(router, ROUTER_PORT, 10.0)
        return F.Restart(lambda: sw.signal(router.name, signal.SIGKILL, expect_exit=True, hold=True), restart)
    return None


def run_case(case: FaultCase, cfg: SuiteConfig) -> FaultScore:
    """Play the scene once with ``case`` injected; always stops and removes what it made."""
    from sim_harness.record import read_record

    run_dir = cfg.out_dir / case.name
    record = run_dir / "run.jsonl"
    argv = {p.hostname: [*_with_record(p.argv, record)] for p in cfg.plans if p.service == "harness"}
    sw = Swarm(list(cfg.plans), run_dir, cfg.repo,
               env_overrides={"vehicle": {"V2V_VEHICLES": ",".join(cfg.vehicle_ids)}},
               argv_overrides=argv)
    window: list[float | None] = [None, None]
    hangs: list[str] = []
    clock = None
    with sw:
        record.unlink(missing_ok=True)
        routers = tuple({p.service for p in cfg.plans if is_router(p)})
        sw.start_all(only=routers)
        scheme = "tcp" if cfg.certs is None else "tls"
        clock = SceneClock(f"{scheme}/{clock_router(sw, cfg).host.addr}:{ROUTER_PORT}", cfg.certs)
        try:
            sw.start_all(only=tuple({p.service for p in cfg.plans} - set(routers)))
            harness = next(pr for pr in sw.procs.values() if pr.plan.service == "harness")
            fault = make_fault(case, sw, cfg)
            t_limit = time.monotonic() + cfg.start_timeout_s + cfg.duration_s + 20.0
            while time.monotonic() < t_limit and harness.alive():
                sw.supervise()
                now = clock.now_s()
                if fault is not None and now is not None:
                    if window[0] is None and now >= case.start_s:
                        fault.start()
                        window[0] = clock.now_s()
                    elif (window[1] is None and fault.active and case.duration_s is not None
                          and now >= case.start_s + case.duration_s):
                        fault.stop()
                        window[1] = clock.now_s()
                time.sleep(0.05)
            if fault is not None and fault.active:
                fault.stop()
            sw.supervise()
            if harness.alive():
                hangs.append(f"{harness.name} still running after {cfg.duration_s} s scene + margins")
        finally:
            clock.close()
            hangs += sw.stop_all()
            problems = sw.destroy()
    crashes = tuple(f"{pr.name} exited {pr.crashes[0][1]}"
                    + (f" ({len(pr.crashes)} times, restarted per policy)" if len(pr.crashes) > 1 else "")
                    for pr in sw.procs.values()
                    if pr.crashes and (pr.plan.service != "harness" or any(c for _, c in pr.crashes)))
    rss = max((pr.max_rss_mb for pr in sw.procs.values()), default=0.0)
    if not record.exists():
        return FaultScore(case.name, 0, 0, 0, 0, None, 0, rss, crashes, tuple(hangs),
                          (f"no run record at {record}; logs in {run_dir}", *problems))
    rec = read_record(record)
    origin = clock.origin_ns if clock.origin_ns is not None else (rec.ticks[0]["stamp_ns"] if rec.ticks else 0)
    frames = frame_verdicts(rec.ticks, rec.reports, origin)
    expected = int(cfg.duration_s * float(rec.header.get("lidar_rate_hz", 10.0)))
    s = score(case.name, frames, cfg.victim, (window[0] or case.start_s, window[1]),
              len(collisions(rec.ticks)), rss, cfg.rss_limit_mb, crashes, tuple(hangs),
              expected_frames=expected,
              lag_s=report_lag_s(rec.ticks, rec.reports, cfg.victim, float(rec.header.get("control_dt", 0.03))))
    seen = clock.fdii_seen.get(cfg.victim)
    recorded = sum(1 for r in rec.reports if r["vehicle_id"] == cfg.victim)
    if seen is not None and not s.ok:
        problems.append(f"observer on the sensor-bus router saw {seen[0]} FdiiReports of {cfg.victim} "
                        f"(last at t={seen[1]:.2f} s), the record has {recorded}")
    if problems:
        s = FaultScore(**{**s.__dict__, "problems": (*s.problems, *problems)})
    return s


def _with_record(argv: tuple[str, ...], record: Path) -> list[str]:
    out = list(argv)
    if "--record" in out:
        out[out.index("--record") + 1] = str(record)
    else:
        out += ["--record", str(record)]
    return out
