"""``v2v harness SCENARIO --connect ENDPOINT [--mode lockstep|realtime] [--record PATH]``.

The Zenoh shell around :class:`sim_harness.engine.Simulation`. It answers the default map
on ``sim/v1/map`` (queryable), waits until every vehicle's liveliness token
``v2v/v1/alive/{id}`` is present, then per control tick publishes each vehicle's SimLidar
(when a frame is due) on ``sim/v1/veh/{id}/lidar``, its SimState on ``sim/v1/veh/{id}/state``
and the SimClock, and collects ControlCommands (``v2v/v1/veh/*/cmd``) and FdiiReports
(``v2v/v1/veh/*/fdii``) into the run record.

- ``lockstep``: each tick waits for every vehicle's command for that tick, up to
  ``--deadline-ms``; a vehicle that misses it counts a miss and holds its input. With all
  commands on time a run is deterministic for the scenario seed.
- ``realtime``: ticks on the wall clock every control_dt; each vehicle's newest command is
  applied once (a tick without a fresh one counts a miss and holds, as in lockstep).

Zenoh callbacks only enqueue; the main thread decodes, steps and publishes. Bad messages are
counted per cause, logged once and dropped. SIGTERM/SIGINT stop the run cleanly; the session
is closed in ``finally``. Exit codes: 0 ok, 1 the scene failed (an ``expect:`` label or the AO
check), 2 bad scenario or arguments, 3 vehicles not alive in time or no router.
"""

from __future__ import annotations

import dataclasses

import argparse
import dataclasses
import logging
import queue
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass

import numpy as np

from proto import keys
from proto.control import ControlCommand
from proto.envelope import decode, encode
from proto.errors import WireError
from proto.fdii import FdiiReport
from proto.sim import SimClock
from sim_harness.engine import Simulation
from sim_harness.record import RecordWriter
from sim_harness.scenario import ScenarioError, load_scenario

HELP = "play a scenario (world, LiDARs, attacker) for the vehicles over Zenoh and record the run"
log = logging.getLogger("v2v.harness")


@dataclass(frozen=True)
class HarnessSettings:
    scenario: str
    connect: tuple[str, ...]
    mode: str = "lockstep"
    record: str | None = None
    deadline_ms: float = 1000.0
    alive_timeout_s: float = 30.0
    seed: int | None = None
    certs: str | None = None
    """Secure mode: certificate folder (mutual TLS as the party ``harness``)."""

    def __post_init__(self) -> None:
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"--mode must be lockstep or realtime, got {self.mode!r}")
        if not self.connect or not all("/" in e for e in self.connect):
            raise ValueError(f"--connect needs endpoints like tcp/127.0.0.1:7447, got {self.connect}")
        if not (1.0 <= self.deadline_ms <= 600_000):
            raise ValueError("--deadline-ms must be in [1, 600000]")
        if not (0.1 <= self.alive_timeout_s <= 3600):
            raise ValueError("--alive-timeout-s must be in [0.1, 3600]")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--connect", action="append", required=True, help="Zenoh endpoint (repeatable)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--record", help="write the run record (JSONL) here")
    p.add_argument("--deadline-ms", type=float, default=1000.0, help="lockstep: wait per tick for commands")
    p.add_argument("--alive-timeout-s", type=float, default=30.0, help="wait for the vehicles' liveliness")
    p.add_argument("--seed", type=int, help="override the scenario seed")
    p.add_argument("--secure", action="store_true", help="mutual TLS as the party 'harness'")
    p.add_argument("--certs", default="certs", help="certificate folder (secure mode)")


def run(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        settings = HarnessSettings(args.scenario, tuple(args.connect), args.mode, args.record,
                                   args.deadline_ms, args.alive_timeout_s, args.seed,
                                   args.certs if args.secure else None)
        sc = load_scenario(settings.scenario)
    except (ValueError, ScenarioError) as e:
        print(f"v2v harness: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    return HarnessShell(settings, sc, stop).run()


class HarnessShell:
    def __init__(self, settings: HarnessSettings, scenario, stop: threading.Event | None = None) -> None:
        self.settings = settings
        self.sc = scenario
        self.seed = scenario.seed if settings.seed is None else settings.seed
        self.sim = Simulation(scenario, np.random.default_rng(self.seed))
        self.ids = set(self.sim.vehicle_ids)
        self.inbox: queue.SimpleQueue = queue.SimpleQueue()
        self.stop = stop or threading.Event()
        self.counters: Counter = Counter()
        self.alive: set[str] = set()
        self.latest: dict[str, ControlCommand] = {}
        self.applied: dict[str, int] = {}
        self.writer = RecordWriter(settings.record) if settings.record else None
        self.map_bytes = encode(self.sim.sim_map)

    # --- zenoh plumbing --------------------------------------------------------------
    def _open(self):
        import zenoh
        from services.zconfig import ZenohSettings, build_config

        tls = None
        if self.settings.certs is not None:
            from deploy.certs import tls_files_for

            tls = tls_files_for(self.settings.certs, "harness")
        conf = build_config(ZenohSettings(mode="client", connect=self.settings.connect, tls=tls))
        deadline = time.monotonic() + self.settings.alive_timeout_s
        while True:
            try:
                return zenoh.open(conf)
            except zenoh.ZError as e:
                if time.monotonic() > deadline or self.stop.is_set():
                    raise RuntimeError(f"cannot open a zenoh session to {self.settings.connect}: {e}") from None
                time.sleep(0.2)

    def run(self) -> int:
        import zenoh

        t_start = time.monotonic()
        try:
            session = self._open()
        except RuntimeError as e:
            log.error("%s", e)
            return 3
        decls: list = []
        code = 0
        try:
            cc = zenoh.CongestionControl.BLOCK if self.settings.mode == "lockstep" else zenoh.CongestionControl.DROP
            self.pubs = {(v, t): session.declare_publisher(keys.sim_vehicle_key(v, t), congestion_control=cc)
                         for v in self.sim.vehicle_ids for t in ("lidar", "state")}
            self.clock = session.declare_publisher(keys.SIM_CLOCK_KEY)
            decls += [*self.pubs.values(), self.clock]
            self.map_q = session.declare_queryable(keys.SIM_MAP_KEY, zenoh.handlers.FifoChannel(64))
            decls.append(self.map_q)
            for topic in ("cmd", "fdii"):
                decls.append(session.declare_subscriber(
                    keys.all_vehicle_topic_wildcard(topic),
                    lambda s, t=topic: self.inbox.put((t, str(s.key_expr), s.payload.to_bytes()))))
            decls.append(session.liveliness().declare_subscriber(
                keys.ALIVE_WILDCARD, lambda s: self.inbox.put(("alive", str(s.key_expr), str(s.kind))),
                history=True))
            if self.writer:
                self.writer.header(self.sc, self.settings.mode, seed_used=self.seed,
                                   deadline_ms=self.settings.deadline_ms)
            if not self._wait_alive():
                code = 3
            else:
                code = self._loop()
        finally:
            try:
                if "clock" in self.__dict__:
                    self.clock.put(encode(SimClock(self.sim.tick, self.sim.stamp_ns, False)))
            except zenoh.ZError as e:
                log.warning("final clock not sent: %s", e)
            for d in reversed(decls):
                try:
                    d.undeclare()
                except zenoh.ZError:
                    pass
            session.close()
            self._finish(code, time.monotonic() - t_start)
        if code == 0 and self.sim.failures:
            code = 1
        return code

    def _finish(self, code: int, wall_s: float) -> None:
        sim = self.sim
        for f in sim.failures:
            log.error("scene failed: %s", f)
        for w in sim.warnings:
            log.warning("%s", w)
        log.info("%s: %d ticks, misses %s, collisions %s, %.1f s", self.sc.name, sim.tick, sim.misses,
                 sorted(sim.collisions_seen), wall_s)
        if self.writer:
            self.writer.summary(ticks=sim.tick, frames=sim.seq + 1, misses=sim.misses, counters=dict(self.counters),
                                collisions=sorted(list(c) for c in sim.collisions_seen), failures=sim.failures,
                                warnings=sim.warnings, exit_code=code if code or not sim.failures else 1,
                                wall_s=wall_s, stopped=self.stop.is_set())
            self.writer.close()

    # --- inbox -----------------------------------------------------------------------
    def _serve_map(self) -> None:
        while (q := self.map_q.try_recv()) is not None:
            q.reply(keys.SIM_MAP_KEY, self.map_bytes)

    def _drain(self, timeout_s: float, tick: int) -> dict[str, ControlCommand]:
        """Process inbox items for up to ``timeout_s``; returns commands for ``tick``."""
        got: dict[str, ControlCommand] = {}
        end = time.monotonic() + timeout_s
        while True:
            self._serve_map()
            try:
                item = self.inbox.get(timeout=max(0.0, min(0.005, end - time.monotonic())))
            except queue.Empty:
                item = None
            if item is not None:
                self._handle(item, tick, got)
            if time.monotonic() >= end:
                # behind schedule: still take everything already queued, so reports are
                # recorded when they arrived rather than piling up one per tick
                while True:
                    try:
                        self._handle(self.inbox.get_nowait(), tick, got)
                    except queue.Empty:
                        return got

    def _handle(self, item: tuple, tick: int, got: dict[str, ControlCommand]) -> None:
        kind, key, payload = item
        try:
            parsed = keys.parse_key(key)
            if kind == "alive":
                (self.alive.add if payload.endswith("PUT") else self.alive.discard)(parsed.vehicle_id)
                return
            if parsed.vehicle_id not in self.ids:
                self.counters[f"unknown_vehicle_{kind}"] += 1
                return
            if kind == "cmd":
                cmd = decode(payload, expect=ControlCommand)
                if cmd.vehicle_id != parsed.vehicle_id:
                    raise WireError(f"command of {cmd.vehicle_id} on {key}", "key_mismatch")
                self.latest[cmd.vehicle_id] = cmd
                if cmd.tick == tick:
                    got[cmd.vehicle_id] = cmd
                elif cmd.tick < tick and self.settings.mode == "lockstep":
                    self.counters["late_cmd"] += 1
            elif kind == "fdii":
                rep = decode(payload, expect=FdiiReport)
                if rep.vehicle_id != parsed.vehicle_id:
                    raise WireError(f"report of {rep.vehicle_id} on {key}", "key_mismatch")
                if self.writer:
                    self.writer.report(rep, tick)
                self.counters["reports"] += 1
        except WireError as e:
            c = f"bad_{kind}_{e.cause}"
            self.counters[c] += 1
            if self.counters[c] == 1:
                log.warning("dropped a bad %s on %s (%s): %s", kind, key, e.cause, e)

    def _wait_alive(self) -> bool:
        deadline = time.monotonic() + self.settings.alive_timeout_s
        log.info("waiting up to %.1f s for vehicles %s", self.settings.alive_timeout_s, sorted(self.ids))
        while not self.stop.is_set():
            self._drain(0.05, -1)
            if self.ids <= self.alive:
                log.info("all vehicles alive: %s", sorted(self.alive))
                return True
            if time.monotonic() > deadline:
                log.error("vehicles not alive after %.1f s: %s", self.settings.alive_timeout_s,
                          sorted(self.ids - self.alive))
                return False
        return False

    # --- the loop --------------------------------------------------------------------
    def _loop(self) -> int:
        sim, lockstep = self.sim, self.settings.mode == "lockstep"
        dt = self.sc.control_dt
        t0 = time.monotonic()
        while not sim.done and not self.stop.is_set():
            ta = time.perf_counter()
            obs = sim.observe()
            tb = time.perf_counter()
            for vid, msg in obs.lidar.items():
                self.pubs[(vid, "lidar")].put(encode(msg))
            for vid, st in obs.states.items():
                self.pubs[(vid, "state")].put(encode(dataclasses.replace(st, lockstep=True) if lockstep else st))
            self.clock.put(encode(SimClock(obs.tick, obs.stamp_ns, True)))
            tc = time.perf_counter()
            if lockstep:
                got: dict[str, ControlCommand] = {}
                end = time.monotonic() + self.settings.deadline_ms / 1e3
                while len(got) < len(self.ids) and time.monotonic() < end and not self.stop.is_set():
                    got.update(self._drain(min(0.002, max(0.0, end - time.monotonic())), obs.tick))
                cmds = got
            else:
                self._drain(max(0.0, t0 + (obs.tick + 1) * dt - time.monotonic()), obs.tick)
                if time.monotonic() > t0 + (obs.tick + 1) * dt + dt:
                    self.counters["overrun"] += 1
                # each command is applied once: u is a per-step input (a velocity change for
                # the double integrator), so a stale one must not be integrated again
                cmds = {v: c for v, c in self.latest.items() if c.tick > self.applied.get(v, -1)}
                self.applied.update({v: c.tick for v, c in cmds.items()})
            td = time.perf_counter()
            sim.step(cmds, require_tick=lockstep)
            te = time.perf_counter()
            if self.writer:
                self.writer.tick(obs, cmds, {"observe_ms": (tb - ta) * 1e3, "publish_ms": (tc - tb) * 1e3,
                                             "wait_ms": (td - tc) * 1e3, "step_ms": (te - td) * 1e3})
        # let reports of the last frames arrive
        self._drain(0.2, sim.tick)
        return 0
