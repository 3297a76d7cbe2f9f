"""The Zenoh shell around :class:`services.node.brain.VehicleBrain`.

Thin on purpose: open the session, move bytes between the wire and the brain, count what
went wrong. Zenoh callbacks only enqueue; the vehicle's own loop does the work, and a small
query worker answers neighbours' scan queries (so our FDII never delays their replies).
The session is always closed (notes/zenoh.md: an open session can hang the interpreter at
exit), and SIGTERM/Ctrl-C stop the loop within a poll period.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass

from proto import keys
from proto.errors import WireError
from services.node.brain import QueryRefused, VehicleBrain
from services.zconfig import ZenohSettings, build_config

log = logging.getLogger("v2v.vehicle")


@dataclass(frozen=True)
class NodeSettings:
    """Run-time settings of the shell (the brain has its own VehicleConfig)."""

    zenoh: ZenohSettings
    sim_zenoh: ZenohSettings | None = None
    """The sensor bus to the harness (LiDAR, state, commands); None: the V2V session."""
    open_timeout_s: float = 30.0
    """Give up if no router answers for this long at start-up."""
    map_timeout_s: float = 30.0
    """Wait this long for the harness's default map (sim/v1/map)."""
    inbox_size: int = 256
    poll_s: float = 0.05
    sync_wait_s: float = 2.0
    """Lockstep: how long the control thread waits for the named frame's FDII."""
    query_wait_fraction: float = 0.75
    """A neighbour asking for a frame we have not received yet waits at most this share of
    the query deadline for it to arrive."""
    sensor_silence_s: float = 1.5
    """No LiDAR frame from the sensor bus for this long after the first one is a sensor-bus
    outage: counted (``sensor_silence``) and logged once per outage (issue 7)."""

    def __post_init__(self) -> None:
        if not (0 < self.open_timeout_s <= 600 and 0 < self.map_timeout_s <= 600):
            raise ValueError("timeouts must be in (0, 600] s")
        if not (0.2 <= self.sensor_silence_s <= 600):
            raise ValueError("sensor_silence_s must be in [0.2, 600] s")
        if not (8 <= self.inbox_size <= 100_000):
            raise ValueError("inbox_size must be in [8, 100000]")


#: Stages of a frame in the status (``stage_ms``): LiDAR sample in -> our loop takes it
#: (inbox), our perception (perceive), waiting for the neighbours' answers after it (wait),
#: decoding them and FDII (fdii), the new report -> its command is sent (command).
_STAGES = ("inbox", "perceive", "wait", "fdii", "command")

#: Marker in the state queue: replan from the newest state (a new FDII report arrived).
_REPLAN = object()


class VehicleNode:
    """One vehicle process: ``run(stop)`` until ``stop`` is set."""

    def __init__(self, brain: VehicleBrain, settings: NodeSettings, signer=None, verifier=None) -> None:
        self.brain = brain
        self.settings = settings
        self.inbox: queue.Queue = queue.Queue(maxsize=settings.inbox_size)
        self.states: queue.Queue = queue.Queue(maxsize=16)
        self._fdii_done = threading.Condition()
        self.queries: queue.Queue = queue.Queue(maxsize=64)
        self.counters: Counter[str] = Counter()
        self.alive: set[str] = set()
        self.reply_ms: deque[float] = deque(maxlen=1000)
        self.frame_ms: deque[float] = deque(maxlen=1000)
        self.stage_ms: dict[str, deque[float]] = {k: deque(maxlen=1000) for k in _STAGES}
        """Where a frame's time goes, per frame (``_STAGES``); in the status as p50/p95."""
        self._replan_at: float | None = None
        self._replan_lock = threading.Lock()
        self.bytes_sent: Counter[str] = Counter()
        from services.ratelimit import RateLimiter

        # a neighbour publishes at the LiDAR rate (10 Hz) and asks once per frame: 5x slack
        self.limit_occupied = RateLimiter(rate_hz=50.0, burst=50.0)
        self.limit_queries = RateLimiter(rate_hz=50.0, burst=50.0)
        self._stop = threading.Event()
        self._last_lidar: float | None = None
        """monotonic time of the newest LiDAR frame from the sensor bus (None: none yet)."""
        self._silent_since: float | None = None
        self._encode_kw = {} if signer is None else {"signer": signer.name, "sign": signer.sign}
        self.brain.set_codec(encode_kw=self._encode_kw, verifier=verifier)

    # ---- callbacks: enqueue only -------------------------------------------------------
    def _enqueue(self, item: tuple) -> None:
        try:
            self.inbox.put_nowait(item)
        except queue.Full:
            self.counters["inbox_overflow"] += 1

    def _on_lidar_sample(self, sample) -> None:
        self._last_lidar = time.monotonic()
        self._enqueue(("lidar", sample.payload.to_bytes(), time.perf_counter()))

    def _check_sensor_bus(self, now: float) -> None:
        """Count and log a sensor-bus outage (no LiDAR frame for ``sensor_silence_s``) once,
        and its end with its length."""
        last = self._last_lidar
        if last is None:
            return
        if self._silent_since is None and now - last > self.settings.sensor_silence_s:
            self._silent_since = last
            self.counters["sensor_silence"] += 1
            log.warning("%s: no sensor frame for %.1f s", self.brain.vehicle_id, now - last)
        elif self._silent_since is not None and last > self._silent_since:
            log.warning("%s: sensor frames back after %.1f s", self.brain.vehicle_id, last - self._silent_since)
            self._silent_since = None

    def _on_occupied(self, sample) -> None:
        """Neighbours' occupied areas: rate-limited per sender key before anything else."""
        try:
            sender = keys.parse_key(str(sample.key_expr)).vehicle_id
        except WireError:
            self.counters["bad_occupied_key"] += 1
            return
        if sender == self.brain.vehicle_id:
            return
        if not self.limit_occupied.allow(sender, time.monotonic_ns()):
            self.counters["rate_limited_occupied"] += 1
            return
        self._enqueue(("occupied", sample.payload.to_bytes(), sender))

    def _enqueue_state(self, data: bytes) -> None:
        try:
            self.states.put_nowait(data)
        except queue.Full:
            self.counters["state_overflow"] += 1

    def _on_query(self, query) -> None:
        att = query.attachment
        who = att.to_bytes().decode("utf-8", "replace")[:32] if att is not None else "*"
        if not self.limit_queries.allow(who, time.monotonic_ns()):
            self.counters["rate_limited_query"] += 1
            query.reply_err(b"rate limited")
            return
        try:
            self.queries.put_nowait(query)
        except queue.Full:
            self.counters["query_overflow"] += 1
            query.reply_err(b"busy")

    # ---- the query worker ----------------------------------------------------------------
    def _query_worker(self) -> None:
        while not self._stop.is_set():
            try:
                q = self.queries.get(timeout=0.1)
            except queue.Empty:
                continue
            if q is None:
                return
            try:
                payload = self.brain.answer_query(
                    str(q.parameters),
                    wait_s=self.settings.query_wait_fraction * self.brain.config.query_deadline_s)
                # DROP, never BLOCK (services.zconfig, module notes): a reply that cannot be
                # queued is a late neighbour for the asker, i.e. UNVERIFIED (fail-safe)
                q.reply(q.key_expr, payload, priority=self._interactive, express=True,
                        congestion_control=self._drop)
                self.counters["queries_answered"] += 1
                self.bytes_sent["scan_reply"] += len(payload)
            except QueryRefused as e:
                self.counters[f"query_refused_{e.cause}"] += 1
                q.reply_err(str(e).encode())
            finally:
                del q

    # ---- the loop -----------------------------------------------------------------------
    def _open(self, settings: ZenohSettings):
        import zenoh

        deadline = time.monotonic() + self.settings.open_timeout_s
        conf_err = None
        while not self._stop.is_set() and time.monotonic() < deadline:
            try:
                return zenoh.open(build_config(settings))
            except zenoh.ZError as e:  # router not up yet: retry
                conf_err = e
                time.sleep(0.2)
        raise RuntimeError(f"could not open a zenoh session: {conf_err}")

    def _fetch_map(self, session) -> bool:
        deadline = time.monotonic() + self.settings.map_timeout_s
        while not self._stop.is_set() and time.monotonic() < deadline:
            for reply in session.get(keys.SIM_MAP_KEY, timeout=1.0):
                if reply.ok is not None:
                    try:
                        self.brain.on_map(reply.ok.payload.to_bytes())
                        return True
                    except WireError as e:
                        self.counters[f"bad_map_{e.cause}"] += 1
            time.sleep(0.2)
        return False

    def status_json(self) -> str:
        """The vehicle's status: counters per cause, neighbours alive, reply latency."""
        import json

        st = self.brain.status(self.counters, sorted(self.alive))
        st["bytes_sent"] = dict(self.bytes_sent)
        series = [("reply_ms", self.reply_ms), ("frame_ms", self.frame_ms)]
        series += [(f"{k}_ms", v) for k, v in self.stage_ms.items()]
        for name, values in series:
            if values:
                r = sorted(values)
                st[name] = {"p50": r[len(r) // 2], "p95": r[int(0.95 * (len(r) - 1))], "max": r[-1], "n": len(r)}
        return json.dumps(st)

    def stop(self) -> None:
        self._stop.set()

    def run(self) -> int:
        import zenoh

        vid = self.brain.vehicle_id
        self._interactive = zenoh.Priority.INTERACTIVE_HIGH
        self._drop = zenoh.CongestionControl.DROP
        session = self._open(self.settings.zenoh)
        # the sensor bus: the harness's world, on-board in a real car (same session if unset)
        sim = session if self.settings.sim_zenoh is None else self._open(self.settings.sim_zenoh)
        buses = [session] if sim is session else [session, sim]
        worker = threading.Thread(target=self._query_worker, name=f"query-{vid}", daemon=True)
        control = None
        decls = []
        try:
            # priorities: the command is real time; a neighbour's query and our reply are
            # interactive (they overtake the bulk full-scan stream in zenoh's queues after a
            # lossy spell); the published full scan is bulk data nobody waits for
            prio = {"scan": zenoh.Priority.DATA_LOW, "occupied": zenoh.Priority.DATA,
                    "fdii": zenoh.Priority.DATA, "cmd": zenoh.Priority.REAL_TIME}

            def publishers(topic: str, on: list) -> list:
                return [z.declare_publisher(keys.vehicle_key(vid, topic), priority=prio[topic],
                                            express=topic == "cmd",
                                            congestion_control=zenoh.CongestionControl.DROP) for z in on]

            # V2V on the V2V bus; the command (actuators) on the sensor bus; FDII reports on
            # both (neighbours and observers; the harness's recorder)
            pub = {"scan": publishers("scan", [session]), "occupied": publishers("occupied", [session]),
                   "cmd": publishers("cmd", [sim]), "fdii": publishers("fdii", buses)}
            decls += [p for ps in pub.values() for p in ps]
            decls.append(sim.declare_subscriber(keys.sim_vehicle_key(vid, "lidar"), self._on_lidar_sample))
            decls.append(sim.declare_subscriber(
                keys.sim_vehicle_key(vid, "state"), lambda s: self._enqueue_state(s.payload.to_bytes())))
            decls.append(session.declare_subscriber(
                keys.all_vehicle_topic_wildcard("occupied"), self._on_occupied))
            decls.append(session.declare_queryable(keys.vehicle_key(vid, "scan"), self._on_query))
            for z in buses:
                decls.append(z.declare_queryable(
                    keys.vehicle_key(vid, "status"), lambda q: q.reply(q.key_expr, self.status_json().encode())))
            decls.append(session.liveliness().declare_subscriber(
                keys.ALIVE_WILDCARD, lambda s: self._enqueue(("alive", str(s.key_expr), str(s.kind))),
                history=True))
            log.info("%s: warm-up %.2f s", vid, self.brain.warm_up())
            worker.start()
            decls += [z.liveliness().declare_token(keys.alive_key(vid)) for z in buses]
            if not self._fetch_map(sim):
                log.error("%s: no default map from the harness within %.0f s", vid, self.settings.map_timeout_s)
                return 3
            log.info("%s: running", vid)
            control = threading.Thread(target=self._control_loop, args=(pub,), name=f"control-{vid}", daemon=True)
            control.start()
            while not self._stop.is_set():
                try:
                    item = self.inbox.get(timeout=self.settings.poll_s)
                except queue.Empty:
                    self._check_sensor_bus(time.monotonic())
                    continue
                self._check_sensor_bus(time.monotonic())
                for it in self._coalesce(item):
                    self._dispatch(session, pub, it)
            return 0
        finally:
            self._stop.set()
            log.warning("%s: final status %s", vid, self.status_json())
            self.queries.put(None)
            if worker.is_alive():
                worker.join(timeout=1.0)
            if control is not None:
                control.join(timeout=1.0)
            for d in reversed(decls):
                try:
                    d.undeclare()
                except zenoh.ZError:
                    pass
            for z in reversed(buses):
                z.close()

    def _put(self, pub, topic: str, data: bytes) -> None:
        for p in pub[topic]:
            p.put(data)
        self.bytes_sent[topic] += len(data)

    def _coalesce(self, first: tuple) -> list[tuple]:
        """Everything queued, with only the newest LiDAR frame kept: a vehicle that fell
        behind skips stale frames (counted) instead of answering them late."""
        items = [first]
        while True:
            try:
                items.append(self.inbox.get_nowait())
            except queue.Empty:
                break
        lidar = [i for i, it in enumerate(items) if it[0] == "lidar"]
        if len(lidar) > 1:
            self.counters["lidar_skipped_behind"] += len(lidar) - 1
            drop = set(lidar[:-1])
            items = [it for i, it in enumerate(items) if i not in drop]
        return items

    # ---- the control thread -----------------------------------------------------------
    def _control_loop(self, pub) -> None:
        """Answer every SimState with a command from the latest unsafe region. In lockstep
        the harness waits for this tick, so wait (bounded) for the FDII of the frame the
        state names: the distributed run then equals the in-process run. In realtime a new
        FDII report also replans at once from the newest state (``_REPLAN``): the car reacts
        to a new unsafe region without waiting for the next control tick."""
        last: bytes | None = None
        while not self._stop.is_set():
            try:
                data = self.states.get(timeout=self.settings.poll_s)
            except queue.Empty:
                continue
            items = [data]
            while True:  # only the newest state matters
                try:
                    items.append(self.states.get_nowait())
                except queue.Empty:
                    break
            fresh = [d for d in items if d is not _REPLAN]
            self.counters["state_skipped_behind"] += max(len(fresh) - 1, 0)
            if fresh:
                data = last = fresh[-1]
            elif last is None:
                continue
            else:
                data = last
            try:
                st = self.brain.peek_state(data)
                if not fresh and st.lockstep:
                    continue          # lockstep: exactly one command per state
                if st.lockstep and st.lidar_seq >= 0:
                    with self._fdii_done:
                        ok = self._fdii_done.wait_for(
                            lambda: self.brain.fdii_seq >= st.lidar_seq or self._stop.is_set(),
                            timeout=self.settings.sync_wait_s)
                    if not ok:
                        self.counters["control_without_fresh_fdii"] += 1
                cmd = self.brain.on_state(data)
                if cmd is not None:
                    self._put(pub, "cmd", cmd.data)
                    with self._replan_lock:
                        t_replan, self._replan_at = self._replan_at, None
                    if t_replan is not None:
                        self.stage_ms["command"].append((time.perf_counter() - t_replan) * 1e3)
            except WireError as e:
                self.counters[f"bad_state_{e.cause}"] += 1
            except Exception as e:  # noqa: BLE001 -- a failed tick is counted; the thread keeps going
                self.counters["control_tick_error"] += 1
                if self.counters["control_tick_error"] == 1:
                    log.exception("%s: control tick failed: %s", self.brain.vehicle_id, e)
                brake = self.brain.brake_command(data, f"internal error in the control tick: {type(e).__name__}")
                if brake is not None:   # a tick without a command would leave the car coasting
                    self._put(pub, "cmd", brake.data)

    def _dispatch(self, session, pub, item: tuple) -> None:
        kind = item[0]
        try:
            if kind == "lidar":
                self.stage_ms["inbox"].append((time.perf_counter() - item[2]) * 1e3)
                self._on_lidar(session, pub, item[1])
            elif kind == "occupied":
                self.brain.on_neighbour_occupied(item[1], sender=item[2])
            elif kind == "alive":
                parsed = keys.parse_key(item[1])
                if parsed.vehicle_id != self.brain.vehicle_id:
                    (self.alive.add if item[2].endswith("PUT") else self.alive.discard)(parsed.vehicle_id)
        except WireError as e:
            self.counters[f"bad_{kind}_{e.cause}"] += 1
            if self.counters[f"bad_{kind}_{e.cause}"] == 1:
                log.warning("%s: dropped bad %s (%s): %s", self.brain.vehicle_id, kind, e.cause, e)

    def _on_lidar(self, session, pub, data: bytes) -> None:
        lidar = self.brain.receive_lidar(data)
        if lidar is None:
            return
        replies: queue.Queue = queue.Queue()
        deadline_s = self.brain.config.query_deadline_s

        def ask(nb: str, params: str, early: bool, timeout_s: float) -> None:
            session.get(f"{keys.vehicle_key(nb, 'scan')}?{params}",
                        handler=lambda r, nb=nb: replies.put((nb, early, r)),
                        timeout=timeout_s, attachment=self.brain.vehicle_id.encode(),
                        priority=self._interactive, express=True,
                        # DROP: zenoh's BLOCK default for queries waits on a saturated link
                        # and can stall every session of the process (services.zconfig);
                        # a dropped query is a late neighbour, i.e. UNVERIFIED (fail-safe)
                        congestion_control=self._drop)

        # the early queries fly while we perceive (brain.plan_prefetch); their answers wait
        # in ``replies`` until we know our ROI
        early = dict(self.brain.plan_prefetch(lidar, sorted(self.alive)))
        t_early = time.perf_counter()
        for nb, params in early.items():
            ask(nb, params, True, 2.0 * deadline_s + 0.1)
        self.counters["queries_prefetched"] += len(early)
        frame = self.brain.perceive_frame(lidar)
        plans = dict(self.brain.plan_queries(frame, sorted(self.alive)))
        t0 = time.perf_counter()
        self.stage_ms["perceive"].append((t0 - t_early) * 1e3)
        for nb, params in plans.items():
            if nb not in early:
                ask(nb, params, False, deadline_s)
        got: dict[str, bytes] = {}
        errors: dict[str, str] = {}
        deadline = t0 + deadline_s
        pending = set(plans)
        asked_again: set[str] = set()
        while pending and time.perf_counter() < deadline:
            try:
                nb, was_early, r = replies.get(timeout=max(0.0, deadline - time.perf_counter()))
            except queue.Empty:
                break
            if nb not in pending or (was_early and nb in asked_again):
                continue
            if was_early and r.ok is not None:
                data = r.ok.payload.to_bytes()
                if not self.brain.covers(data, frame, nb):
                    # our ROI moved out of what we asked for early: ask for this frame's
                    ask(nb, plans[nb], False, max(0.001, deadline - time.perf_counter()))
                    asked_again.add(nb)
                    self.counters["queries_asked_again"] += 1
                    continue
                self.reply_ms.append((time.perf_counter() - t_early) * 1e3)
                got[nb] = data
                pending.discard(nb)
                continue
            if was_early and nb not in asked_again:
                # an early refusal (e.g. no frame yet) is asked again with this frame's ROI
                ask(nb, plans[nb], False, max(0.001, deadline - time.perf_counter()))
                asked_again.add(nb)
                self.counters["queries_asked_again"] += 1
                continue
            pending.discard(nb)
            self.reply_ms.append((time.perf_counter() - (t_early if nb in early and nb not in asked_again else t0)) * 1e3)
            if r.ok is not None:
                got[nb] = r.ok.payload.to_bytes()
            else:
                errors[nb] = r.err.payload.to_bytes().decode("utf-8", "replace")[:120]
        for nb in pending:
            self.counters["neighbour_late"] += 1
        for nb in errors:
            self.counters["neighbour_refused"] += 1
        t_got = time.perf_counter()
        self.stage_ms["wait"].append((t_got - t0) * 1e3)
        report = self.brain.on_neighbour_replies(frame, got, missing=sorted(pending | set(errors)))
        t_done = time.perf_counter()
        self.stage_ms["fdii"].append((t_done - t_got) * 1e3)
        with self._replan_lock:
            self._replan_at = t_done
        with self._fdii_done:
            self._fdii_done.notify_all()
        try:
            self.states.put_nowait(_REPLAN)     # replan now with the new unsafe region
        except queue.Full:
            pass
        self._put(pub, "fdii", report.data)
        self.frame_ms.append((time.perf_counter() - frame.t_received) * 1e3)
        self.counters["frames_processed"] += 1
        # our own areas and full scan (for observers and pose tracking) off the critical path
        self._put(pub, "occupied", frame.occupied_bytes)
        self._put(pub, "scan", frame.scan_bytes)
